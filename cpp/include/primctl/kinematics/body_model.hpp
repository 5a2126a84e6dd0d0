#pragma once
// A body model: a URDF kinematic tree (read with urdfdom, converted to a KDL::Tree by our own small converter:
// Debian's kdl_parser is ROS's) with a floating base at its root link, and a marker set attached to its links.
// Nothing here is specific to the CMU skeleton: any URDF and marker set work (a robot's, for retargeting).
#include <Eigen/Geometry>
#include <kdl/tree.hpp>
#include <string>
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::kinematics {

struct Marker {
    std::string name;
    std::string link;
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // in the link frame, metres
    double weight = 1.0;
    // How firmly calibration holds the given offset, a factor on calibration.offset_prior_frames: an anatomical
    // marker placed by rule (a knee's epicondyle) large, so that the fit cannot turn the link's frame through
    // it; a wand or cluster marker 0 (its place is the subject's).
    double prior = 1.0;
};

// The floating base: where the root link is and how it is turned, in the world.
struct BasePose {
    Eigen::Vector3d position = Eigen::Vector3d::Zero();
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
};

// A joint the URDF couples to another (`<mimic>`): value = multiplier * master + offset, the master being a
// joint that mimics none (a chain of mimics is followed to its first joint).
struct JointMimic {
    int joint = -1;
    int master = -1;
    double multiplier = 1.0;
    double offset = 0.0;
};

// What IK estimates and FK takes: the base pose and one value per movable joint (radians or metres).
struct Configuration {
    BasePose base;
    Vector joints;
};

class BodyModel {
public:
    // Parses URDF text; `source` names it in error messages. Throws primctl::Error on unsupported or broken
    // models (floating or planar joints inside the tree, links reached twice, no links, a joint whose lower
    // position limit is above its upper, mimics in a loop). A root link without geometry whose one child hangs
    // from it by a floating joint (a `world` link, as simulators write) is left out: that child is the root,
    // the floating base. A revolute or prismatic joint's bounds are the URDF's (a `<limit>` without lower and
    // upper: both 0, the joint held there); a continuous joint has none.
    static BodyModel from_urdf(const std::string& urdf_xml, const std::string& source = "<urdf>");
    static BodyModel from_urdf_file(const std::string& path);

    const std::string& name() const { return name_; }
    const std::string& root_link() const { return root_link_; }
    const KDL::Tree& tree() const { return tree_; }
    int joint_count() const { return static_cast<int>(joint_names_.size()); }
    // Movable joints in KDL's q order.
    const std::vector<std::string>& joint_names() const { return joint_names_; }
    int joint_index(const std::string& name) const;  // -1 if absent
    const Vector& lower_limits() const { return lower_; }
    const Vector& upper_limits() const { return upper_; }
    // New limits, one per joint (lower <= upper); throws primctl::Error otherwise.
    void set_limits(const Vector& lower, const Vector& upper);
    const std::vector<std::string>& link_names() const { return link_names_; }  // parents before children
    int link_index(const std::string& name) const;   // -1 if absent
    // The parent of `link` (-1 for the root); a link outside 0..links - 1 throws primctl::Error naming it.
    int parent_link(int link) const { return parents_[checked_link(link)]; }
    // Index in q of the joint that moves `link` relative to its parent, -1 for a fixed joint.
    int joint_of_link(int link) const { return joint_of_link_[checked_link(link)]; }

    // Attaches a marker set (checked against the links); markers keep their order.
    void set_markers(const std::vector<Marker>& markers);
    const std::vector<Marker>& markers() const { return markers_; }
    const std::vector<int>& marker_links() const { return marker_links_; }
    // Pairs of joints (indices in q) that the IK holds to bend alike (IkSettings::coupling_mm_per_deg): the same
    // axis of consecutive segments the markers cannot tell apart, a spine's. Each pair must lie one below the
    // other on a chain (MarkerIk checks). Kept by copies, scaled() and with_origins().
    void set_coupled_joints(const std::vector<std::pair<int, int>>& pairs);
    // Couples a CMU skeleton's spine, for every reader of a human body model (Python's and primd's): the same
    // axis (`<bone>_rz`, `_ry`, `_rx`) of lowerback and upperback, and of upperback and thorax, where the model
    // has both one below the other; a model without them is left as it is.
    void couple_spine();
    const std::vector<std::pair<int, int>>& coupled_joints() const { return coupled_joints_; }

    // The URDF's mimic joints, each following a joint that mimics none (kept by copies).
    const std::vector<JointMimic>& mimics() const { return mimics_; }
    // Sets every mimic joint of `joints` from its master (multiplier * master + offset).
    void apply_mimics(Vector& joints) const;

    Configuration neutral() const;  // base at the origin, joints at 0 clamped into their limits, mimics set

    // Where `link`'s joint sits in its parent link's frame (zero for the root): the parent segment's length
    // along its own axes.
    Eigen::Vector3d origin_in_parent(int link) const;
    // The axis of `link`'s joint in the link's own frame (its turns leave it there); zero for a fixed joint and
    // the root.
    Eigen::Vector3d joint_axis(int link) const;
    // A copy with every segment scaled: the joints of link l's children move to link_scales[l] times their
    // place in l's frame (1 keeps it), so the bone l lengthens or shortens; the markers keep their offsets.
    // A subject's calibration (calibration.hpp) fits these scales.
    BodyModel scaled(const Vector& link_scales) const;
    // A copy with every link's joint moved to origins.col(l) in its parent's frame (the root's column is not
    // used); axes and markers kept. A subject's calibration fits the hip joints' places in the pelvis so.
    BodyModel with_origins(const Eigen::Matrix3Xd& origins) const;

private:
    size_t checked_link(int link) const {
        if (link < 0 || static_cast<size_t>(link) >= parents_.size()) refuse_link(link);
        return static_cast<size_t>(link);
    }
    [[noreturn]] void refuse_link(int link) const;
    // The tree of the segments_, in link order; checks that KDL numbers the joints as joint_of_link_ says.
    void build_tree(const std::string& source);

    std::string name_;
    std::string root_link_;
    KDL::Tree tree_{"root"};
    std::vector<std::string> joint_names_;
    Vector lower_, upper_;
    std::vector<std::string> link_names_;
    std::vector<int> parents_;
    std::vector<Marker> markers_;
    std::vector<int> marker_links_;
    std::vector<std::pair<int, int>> coupled_joints_;
    std::vector<JointMimic> mimics_;
    friend class ForwardKinematics;
    // Per link: the KDL segment reaching it and the index of its joint in q (-1 for fixed).
    std::vector<KDL::Segment> segments_;  // copies: the model may be moved, the tree with it
    std::vector<int> joint_of_link_;
};

// Forward kinematics: world frames of every link and world positions of the markers. Buffers are allocated
// once; compute() does not allocate.
class ForwardKinematics {
public:
    explicit ForwardKinematics(const BodyModel& model);
    void compute(const Configuration& configuration);
    const Eigen::Isometry3d& link_frame(int link) const { return frames_[static_cast<size_t>(link)]; }
    const std::vector<Eigen::Isometry3d>& link_frames() const { return frames_; }
    // 3 x M, after compute().
    const Eigen::Matrix3Xd& markers() const { return markers_; }

private:
    const BodyModel& model_;
    std::vector<Eigen::Isometry3d> frames_;
    Eigen::Matrix3Xd markers_;
};

}  // namespace primctl::kinematics
