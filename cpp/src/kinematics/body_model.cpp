#include "primctl/kinematics/body_model.hpp"

#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <sstream>
#include <urdf_parser/urdf_parser.h>

#include "primctl/common/error.hpp"
#include "urdf_parsing.hpp"

namespace primctl::kinematics {

namespace {

KDL::Frame to_kdl(const urdf::Pose& pose) {
    double x, y, z, w;
    pose.rotation.getQuaternion(x, y, z, w);
    return KDL::Frame(KDL::Rotation::Quaternion(x, y, z, w),
                      KDL::Vector(pose.position.x, pose.position.y, pose.position.z));
}

// As a segment of the KDL tree: the joint's axis and origin in the parent link frame, its tip the child link.
KDL::Segment to_segment(const urdf::Link& link, const std::string& source) {
    const urdf::Joint& joint = *link.parent_joint;
    const KDL::Frame origin = to_kdl(joint.parent_to_joint_origin_transform);
    const KDL::Vector axis(joint.axis.x, joint.axis.y, joint.axis.z);
    const bool moves = joint.type == urdf::Joint::REVOLUTE || joint.type == urdf::Joint::CONTINUOUS ||
                       joint.type == urdf::Joint::PRISMATIC;
    require(!moves || (std::isfinite(axis.Norm()) && axis.Norm() > 1e-12), source, ": joint '", joint.name,
            "' (to link '", link.name, "') has a zero axis (", joint.axis.x, " ", joint.axis.y, " ",
            joint.axis.z, ")");
    switch (joint.type) {
        case urdf::Joint::REVOLUTE:
        case urdf::Joint::CONTINUOUS:
            return KDL::Segment(link.name, KDL::Joint(joint.name, origin.p, origin.M * axis, KDL::Joint::RotAxis),
                                origin);
        case urdf::Joint::PRISMATIC:
            return KDL::Segment(link.name, KDL::Joint(joint.name, origin.p, origin.M * axis, KDL::Joint::TransAxis),
                                origin);
        case urdf::Joint::FIXED:
            return KDL::Segment(link.name, KDL::Joint(joint.name, KDL::Joint::Fixed), origin);
        case urdf::Joint::PLANAR:
            throw Error(source + ": joint '" + joint.name + "' (to link '" + link.name + "') is planar: primctl "
                        "moves a body's root link freely (its floating base) and no joint below it so");
        default:
            throw Error(source + ": joint '" + joint.name + "' (to link '" + link.name + "') is floating; only the "
                        "root link floats (a root link without geometry whose one child floats is left out)");
    }
}

}  // namespace

BodyModel BodyModel::from_urdf(const std::string& urdf_xml, const std::string& source) {
    const urdf::ModelInterfaceSharedPtr parsed = parse_urdf(urdf_xml, source);
    urdf::LinkConstSharedPtr root = parsed->getRoot();
    require(root != nullptr, source, ": the URDF has no root link");
    // A `world` link holding the body by a floating joint: the body's own root is the floating base.
    size_t left_out = 0;
    if (root->child_links.size() == 1 && root->child_joints.size() == 1 &&
        root->child_joints[0]->type == urdf::Joint::FLOATING && !root->visual && !root->collision) {
        root = root->child_links[0];
        left_out = 1;
    }
    BodyModel model;
    model.name_ = parsed->getName();
    model.root_link_ = root->name;
    model.tree_ = KDL::Tree(root->name);
    model.link_names_.push_back(root->name);
    model.parents_.push_back(-1);
    model.joint_of_link_.push_back(-1);
    std::vector<double> lower, upper;
    // Depth-first, children in URDF order: the order in which KDL numbers joints when it copies a tree (as
    // TreeJntToJacSolver does), so q indices agree everywhere. Parents come before children.
    std::function<void(const urdf::LinkConstSharedPtr&, int)> visit = [&](const urdf::LinkConstSharedPtr& link,
                                                                          int parent_index) {
        for (const auto& child : link->child_links) {
            require(model.link_index(child->name) < 0, source, ": link '", child->name, "' is reached twice");
            const KDL::Segment segment = to_segment(*child, source);
            require(model.tree_.addSegment(segment, link->name), source, ": cannot attach link '", child->name,
                    "' to '", link->name, "'");
            model.link_names_.push_back(child->name);
            model.parents_.push_back(parent_index);
            int joint_index = -1;
            if (segment.getJoint().getType() != KDL::Joint::Fixed) {
                joint_index = static_cast<int>(model.joint_names_.size());
                model.joint_names_.push_back(child->parent_joint->name);
                const auto& limits = child->parent_joint->limits;
                const bool bounded = limits && child->parent_joint->type != urdf::Joint::CONTINUOUS;
                require(!bounded || limits->lower <= limits->upper, source, ": joint '", child->parent_joint->name,
                        "' has its lower limit ", limits ? limits->lower : 0.0, " above its upper limit ",
                        limits ? limits->upper : 0.0);
                lower.push_back(bounded ? limits->lower : -1e9);
                upper.push_back(bounded ? limits->upper : 1e9);
            }
            model.joint_of_link_.push_back(joint_index);
            visit(child, static_cast<int>(model.link_names_.size()) - 1);
        }
    };
    visit(root, 0);
    require(model.link_names_.size() + left_out == parsed->links_.size(), source, ": ",
            parsed->links_.size() - left_out - model.link_names_.size(), " links are not connected to the root");
    // Mimic joints, each followed to the first joint of its chain of mimics.
    std::map<int, JointMimic> direct;
    for (const auto& [name, joint] : parsed->joints_) {
        if (!joint->mimic) continue;
        const int j = model.joint_index(name);
        if (j < 0) continue;  // a fixed joint's mimic moves nothing
        const int master = model.joint_index(joint->mimic->joint_name);
        require(master >= 0, source, ": joint '", name, "' mimics '", joint->mimic->joint_name,
                "', which is not a movable joint of the URDF");
        require(std::isfinite(joint->mimic->multiplier) && std::isfinite(joint->mimic->offset), source, ": joint '",
                name, "' mimics '", joint->mimic->joint_name, "' with a multiplier or offset that is not finite");
        direct[j] = JointMimic{j, master, joint->mimic->multiplier, joint->mimic->offset};
    }
    for (const auto& [j, first] : direct) {
        JointMimic resolved = first;
        for (size_t steps = 0; direct.count(resolved.master); ++steps) {
            require(steps < direct.size(), source, ": joint '", model.joint_names_[static_cast<size_t>(j)],
                    "' mimics joints that mimic each other in a loop");
            const JointMimic& next = direct.at(resolved.master);
            resolved = JointMimic{j, next.master, resolved.multiplier * next.multiplier,
                                  resolved.multiplier * next.offset + resolved.offset};
        }
        model.mimics_.push_back(resolved);
    }
    model.lower_ = Eigen::Map<Vector>(lower.data(), static_cast<Index>(lower.size()));
    model.upper_ = Eigen::Map<Vector>(upper.data(), static_cast<Index>(upper.size()));
    model.build_tree(source);
    return model;
}

void BodyModel::build_tree(const std::string& source) {
    if (segments_.empty()) {  // from the tree the URDF was read into
        for (const auto& link : link_names_) segments_.push_back(GetTreeElementSegment(tree_.getSegments().at(link)));
        segments_[0] = KDL::Segment(root_link_);
    } else {
        tree_ = KDL::Tree(root_link_);
        for (size_t l = 1; l < link_names_.size(); ++l)
            require(tree_.addSegment(segments_[l], link_names_[static_cast<size_t>(parents_[l])]), source,
                    ": cannot attach link '", link_names_[l], "'");
    }
    // Check that KDL's numbering, in this tree and in a copy of it, is ours.
    const KDL::Tree copy = tree_;
    const auto& segments = tree_.getSegments();
    const auto& copied = copy.getSegments();
    for (size_t l = 0; l < link_names_.size(); ++l) {
        if (joint_of_link_[l] < 0) continue;
        const int q = joint_of_link_[l];
        require(static_cast<int>(GetTreeElementQNr(segments.at(link_names_[l]))) == q &&
                    static_cast<int>(GetTreeElementQNr(copied.at(link_names_[l]))) == q,
                source, ": KDL joint numbering differs from the model's at '", link_names_[l], "'");
    }
}

Eigen::Vector3d BodyModel::origin_in_parent(int link) const {
    const KDL::Vector p = segments_.at(static_cast<size_t>(link)).getFrameToTip().p;
    return {p.x(), p.y(), p.z()};
}

void BodyModel::set_limits(const Vector& lower, const Vector& upper) {
    require(lower.size() == joint_count() && upper.size() == joint_count(), "limits of model '", name_, "': ",
            lower.size(), " lower and ", upper.size(), " upper for its ", joint_count(), " joints");
    for (int j = 0; j < joint_count(); ++j)
        require(lower[j] <= upper[j], "limits of model '", name_, "': joint ", joint_names_[static_cast<size_t>(j)],
                "'s lower limit ", lower[j], " is above its upper ", upper[j]);
    lower_ = lower;
    upper_ = upper;
}

Eigen::Vector3d BodyModel::joint_axis(int link) const {
    if (link <= 0 || joint_of_link_.at(static_cast<size_t>(link)) < 0) return Eigen::Vector3d::Zero();
    const KDL::Segment& segment = segments_.at(static_cast<size_t>(link));
    const KDL::Vector axis = segment.getFrameToTip().M.Inverse() * segment.getJoint().JointAxis();
    return Eigen::Vector3d(axis.x(), axis.y(), axis.z()).normalized();
}

BodyModel BodyModel::scaled(const Vector& link_scales) const {
    require(link_scales.size() == static_cast<Index>(link_names_.size()), "scaling model '", name_, "': ",
            link_scales.size(), " scales for its ", link_names_.size(), " links");
    for (Index l = 0; l < link_scales.size(); ++l)
        require(std::isfinite(link_scales[l]) && link_scales[l] > 0, "scaling model '", name_, "': link '",
                link_names_[static_cast<size_t>(l)], "' has scale ", link_scales[l], " (must be > 0)");
    Eigen::Matrix3Xd origins(3, static_cast<Index>(link_names_.size()));
    origins.col(0).setZero();
    for (size_t l = 1; l < link_names_.size(); ++l)
        origins.col(static_cast<Index>(l)) = link_scales[parents_[l]] * origin_in_parent(static_cast<int>(l));
    return with_origins(origins);
}

BodyModel BodyModel::with_origins(const Eigen::Matrix3Xd& origins) const {
    require(origins.cols() == static_cast<Index>(link_names_.size()), "moving the joints of model '", name_, "': ",
            origins.cols(), " origins for its ", link_names_.size(), " links");
    require(origins.rightCols(origins.cols() - 1).allFinite(), "moving the joints of model '", name_,
            "': an origin is not finite");
    BodyModel out = *this;
    for (size_t l = 1; l < link_names_.size(); ++l) {
        const KDL::Segment& segment = segments_[l];
        KDL::Frame tip = segment.getFrameToTip();
        const Eigen::Vector3d p = origins.col(static_cast<Index>(l));
        tip.p = KDL::Vector(p.x(), p.y(), p.z());
        const KDL::Joint& joint = segment.getJoint();
        const KDL::Joint moved = joint.getType() == KDL::Joint::Fixed
                                     ? KDL::Joint(joint.getName(), KDL::Joint::Fixed)
                                     : KDL::Joint(joint.getName(), tip.p, joint.JointAxis(), joint.getType());
        out.segments_[l] = KDL::Segment(segment.getName(), moved, tip);
    }
    out.build_tree(name_);
    return out;
}

BodyModel BodyModel::from_urdf_file(const std::string& path) {
    std::ifstream in(path);
    require(in.good(), path, ": cannot read the URDF file");
    std::stringstream text;
    text << in.rdbuf();
    return from_urdf(text.str(), path);
}

int BodyModel::joint_index(const std::string& name) const {
    for (size_t i = 0; i < joint_names_.size(); ++i)
        if (joint_names_[i] == name) return static_cast<int>(i);
    return -1;
}

void BodyModel::refuse_link(int link) const {
    std::ostringstream out;
    out << "link " << link << " is not a link of model '" << name_ << "' (0.." << parents_.size() - 1 << ")";
    throw Error(out.str());
}

int BodyModel::link_index(const std::string& name) const {
    for (size_t i = 0; i < link_names_.size(); ++i)
        if (link_names_[i] == name) return static_cast<int>(i);
    return -1;
}

void BodyModel::couple_spine() {
    // T10 is the only marker between a CMU subject's pelvis and thorax: how a bend is shared among the spine's
    // segments is the coupling's to say (IkSettings::coupling_mm_per_deg).
    static const char* const spine[] = {"lowerback", "upperback", "thorax"};
    auto above = [this](int upper, int lower) {  // joint `upper` on the chain from the root to joint `lower`
        int link = 0;
        while (link < static_cast<int>(link_names_.size()) && joint_of_link(link) != lower) ++link;
        if (link == static_cast<int>(link_names_.size())) return false;
        for (int l = link; l > 0; l = parent_link(l))
            if (joint_of_link(l) == upper) return true;
        return false;
    };
    std::vector<std::pair<int, int>> coupled;
    for (size_t b = 0; b + 1 < std::size(spine); ++b)
        for (const char* dof : {"_rz", "_ry", "_rx"}) {
            const int upper = joint_index(spine[b] + std::string(dof));
            const int lower = joint_index(spine[b + 1] + std::string(dof));
            if (upper >= 0 && lower >= 0 && above(upper, lower)) coupled.emplace_back(upper, lower);
        }
    set_coupled_joints(coupled);
}

void BodyModel::set_coupled_joints(const std::vector<std::pair<int, int>>& pairs) {
    for (const auto& [a, b] : pairs)
        require(a >= 0 && b >= 0 && a < joint_count() && b < joint_count() && a != b, "model '", name_,
                "': coupled joints (", a, ", ", b, ") are not two of its ", joint_count(), " joints");
    coupled_joints_ = pairs;
}

void BodyModel::set_markers(const std::vector<Marker>& markers) {
    std::vector<int> links;
    for (size_t m = 0; m < markers.size(); ++m) {
        const int link = link_index(markers[m].link);
        require(link >= 0, "marker '", markers[m].name, "' is on link '", markers[m].link, "', which model '", name_,
                "' does not have");
        require(markers[m].offset.allFinite(), "marker '", markers[m].name, "' has a non-finite offset");
        require(markers[m].weight >= 0 && std::isfinite(markers[m].weight), "marker '", markers[m].name,
                "' has weight ", markers[m].weight, " (must be >= 0)");
        for (size_t k = 0; k < m; ++k)
            require(markers[k].name != markers[m].name, "marker '", markers[m].name, "' is defined twice");
        links.push_back(link);
    }
    markers_ = markers;
    marker_links_ = links;
}

void BodyModel::apply_mimics(Vector& joints) const {
    for (const JointMimic& mimic : mimics_)
        joints[mimic.joint] = mimic.multiplier * joints[mimic.master] + mimic.offset;
}

Configuration BodyModel::neutral() const {
    Configuration c;
    c.joints = Vector::Zero(joint_count()).cwiseMax(lower_).cwiseMin(upper_);
    apply_mimics(c.joints);
    return c;
}

ForwardKinematics::ForwardKinematics(const BodyModel& model)
    : model_(model), frames_(model.link_names().size(), Eigen::Isometry3d::Identity()),
      markers_(3, static_cast<Index>(model.markers().size())) {}

void ForwardKinematics::compute(const Configuration& configuration) {
    require(configuration.joints.size() == model_.joint_count(), "configuration has ", configuration.joints.size(),
            " joint values, model '", model_.name(), "' has ", model_.joint_count(), " joints");
    Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
    base.linear() = configuration.base.rotation;
    base.translation() = configuration.base.position;
    frames_[0] = base;
    for (size_t l = 1; l < frames_.size(); ++l) {
        const int j = model_.joint_of_link_[l];
        const KDL::Frame f = model_.segments_[l].pose(j >= 0 ? configuration.joints[j] : 0.0);
        Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
        for (int r = 0; r < 3; ++r) {
            local.translation()[r] = f.p(r);
            for (int c = 0; c < 3; ++c) local.linear()(r, c) = f.M(r, c);
        }
        frames_[l] = frames_[static_cast<size_t>(model_.parents_[l])] * local;
    }
    for (size_t m = 0; m < model_.markers().size(); ++m)
        markers_.col(static_cast<Index>(m)) =
            frames_[static_cast<size_t>(model_.marker_links()[m])] * model_.markers()[m].offset;
}

}  // namespace primctl::kinematics
