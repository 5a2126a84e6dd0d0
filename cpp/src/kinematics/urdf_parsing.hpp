#pragma once
// urdfdom's parser, its complaints made part of the error instead of lines on stderr (console_bridge prints
// "Error: ... at line 100 in ./urdf_parser/src/model.cpp" before primctl's own message otherwise).
#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <mutex>
#include <string>

#include "primctl/common/error.hpp"

namespace primctl::kinematics {

// The parsed URDF; throws primctl::Error naming `source` and urdfdom's first complaint when it does not parse.
inline urdf::ModelInterfaceSharedPtr parse_urdf(const std::string& urdf_xml, const std::string& source) {
    class Collect final : public console_bridge::OutputHandler {
    public:
        void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
            if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR && first.empty()) first = text;
        }
        std::string first;
    };
    static std::mutex handler;  // console_bridge's handler is one for the process
    Collect collect;
    urdf::ModelInterfaceSharedPtr parsed;
    {
        const std::lock_guard<std::mutex> lock(handler);
        console_bridge::useOutputHandler(&collect);
        parsed = urdf::parseURDF(urdf_xml);
        console_bridge::restorePreviousOutputHandler();
    }
    // TinyXML, urdfdom's XML parser, reads no document type declaration's entities: the document ends before
    // its robot element.
    const bool entities = urdf_xml.find("<!ENTITY") != std::string::npos;
    const bool xacro = urdf_xml.find("<xacro:") != std::string::npos || urdf_xml.find("${") != std::string::npos;
    require(parsed != nullptr, source, ": not a valid URDF (", collect.first.empty() ? "urdfdom could not parse it"
                                                                                   : "urdfdom: " + collect.first,
            entities ? "; its <!DOCTYPE> declares entities (<!ENTITY ...>), which urdfdom's XML parser does not "
                       "expand: write their values in their place, as xacro does"
                     : "",
            xacro ? "; it has xacro macros or ${...} expressions not expanded: expand it first (xacro FILE.urdf.xacro "
                    "> FILE.urdf)"
                  : "",
            ")");
    return parsed;
}

}  // namespace primctl::kinematics
