// IK time per frame on a real recording: primctl's marker IK against KDL's TreeIkSolverPos_NR_JL in the same
// run. Run through benchmarks/bench_ik.py, which prepares the data:
//   bench_ik MODEL.urdf MARKERS.txt FRAMES.bin [--no-kdl]
// MARKERS.txt: one marker per line, "name link x y z weight". FRAMES.bin: int64 n, M, J, then per frame the M x 3
// observed markers (NaN = occluded), the true base position (3), rotation (9, row-major) and joints (J).
// KDL's tree IK wants a full 6-D frame for every endpoint, which markers do not give; it is fed the true frames
// of the hands, feet and head relative to the (true) base, i.e. an easier problem than marker IK.
#include <kdl/treefksolverpos_recursive.hpp>
#include <kdl/treeiksolverpos_nr_jl.hpp>
#include <kdl/treeiksolvervel_wdls.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>

#include "primctl/kinematics/marker_ik.hpp"

using namespace primctl;
using namespace primctl::kinematics;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
    const bool kdl_reference = argc == 4;
    if (argc != 4 && !(argc == 5 && std::string(argv[4]) == "--no-kdl")) {
        std::fprintf(stderr, "usage: bench_ik MODEL.urdf MARKERS.txt FRAMES.bin [--no-kdl]\n");
        return 2;
    }
    BodyModel model = BodyModel::from_urdf_file(argv[1]);
    std::vector<Marker> markers;
    std::ifstream marker_file(argv[2]);
    for (std::string line; std::getline(marker_file, line);) {
        std::istringstream in(line);
        Marker m;
        in >> m.name >> m.link >> m.offset.x() >> m.offset.y() >> m.offset.z() >> m.weight;
        if (!m.name.empty()) markers.push_back(m);
    }
    model.set_markers(markers);
    std::ifstream data(argv[3], std::ios::binary);
    std::int64_t header[3];
    data.read(reinterpret_cast<char*>(header), sizeof header);
    const Index n = header[0], M = header[1], J = header[2];
    if (M != static_cast<Index>(markers.size()) || J != model.joint_count()) {
        std::fprintf(stderr, "bench_ik: the data do not fit the model\n");
        return 2;
    }
    std::vector<Eigen::Matrix3Xd> observed(n, Eigen::Matrix3Xd(3, M));
    std::vector<Configuration> truth(n, model.neutral());
    for (Index i = 0; i < n; ++i) {
        data.read(reinterpret_cast<char*>(observed[i].data()), static_cast<std::streamsize>(sizeof(double) * 3 * M));
        double base[12];
        data.read(reinterpret_cast<char*>(base), sizeof base);
        truth[i].base.position = Eigen::Vector3d(base[0], base[1], base[2]);
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) truth[i].base.rotation(r, c) = base[3 + 3 * r + c];
        data.read(reinterpret_cast<char*>(truth[i].joints.data()), static_cast<std::streamsize>(sizeof(double) * J));
    }

    // primctl: warm-started marker IK, first frame placed by the rigid fit, tracked as every stream is (a limb
    // that stops fitting tried again, MarkerIk::track).
    MarkerIk ik(model);
    Configuration state = model.neutral();
    ik.initialize(observed[0], state);
    for (int k = 0; k < 5; ++k) ik.solve(observed[0], state);
    std::vector<double> rms(n);
    Index iterations = 0;
    auto start = Clock::now();
    for (Index i = 0; i < n; ++i) {
        const IkResult r = ik.track(observed[i], state);
        rms[i] = r.rms;
        iterations += r.iterations;
    }
    const double ours = std::chrono::duration<double>(Clock::now() - start).count() / double(n);
    std::sort(rms.begin(), rms.end());
    std::printf("primctl marker IK: %ld markers, %d joints + 6-DoF base, %ld frames\n", (long)M, model.joint_count(), (long)n);
    std::printf("  %.3f ms/frame (%.0f frames/s), %.2f iterations/frame, marker RMS median %.3f mm, p95 %.3f mm\n",
                1e3 * ours, 1.0 / ours, double(iterations) / double(n), 1e3 * rms[n / 2], 1e3 * rms[n * 95 / 100]);
    std::printf("  goal <= 0.1 ms/frame (issue 16): %s\n", ours <= 0.1e-3 ? "met" : "NOT met");

    std::fflush(stdout);
    if (!kdl_reference) return 0;
    // KDL's tree IK on 5 endpoint frames (it is slow: a few hundred frames are enough for its time per frame).
    const Index kdl_frames = std::min<Index>(n, 200);
    const std::vector<std::string> endpoints = {"lhand", "rhand", "lfoot", "rfoot", "head"};
    KDL::JntArray q_min(J), q_max(J), q(J), q_out(J);
    for (int j = 0; j < J; ++j) {
        q_min(j) = model.lower_limits()[j];
        q_max(j) = model.upper_limits()[j];
    }
    KDL::TreeFkSolverPos_recursive fk(model.tree());
    KDL::TreeIkSolverVel_wdls velocity(model.tree(), endpoints);
    KDL::TreeIkSolverPos_NR_JL solver(model.tree(), endpoints, q_min, q_max, fk, velocity, 100, 1e-6);
    std::vector<KDL::Frames> targets(kdl_frames);
    for (Index i = 0; i < kdl_frames; ++i) {
        KDL::JntArray qt(J);
        for (int j = 0; j < J; ++j) qt(j) = truth[i].joints[j];
        for (const auto& e : endpoints) fk.JntToCart(qt, targets[i][e], e);
    }
    for (int j = 0; j < J; ++j) q(j) = truth[0].joints[j];
    std::vector<double> errors;
    int failures = 0;
    start = Clock::now();
    for (Index i = 0; i < kdl_frames; ++i) {
        const double result = solver.CartToJnt(q, targets[i], q_out);
        bool finite = true;
        for (int j = 0; j < J; ++j) finite = finite && std::isfinite(q_out(j));
        if (result < 0 || !finite) {
            ++failures;
            continue;  // keep the last good solution as the next start
        }
        q = q_out;
    }
    const double theirs = std::chrono::duration<double>(Clock::now() - start).count() / double(kdl_frames);
    for (Index i = kdl_frames - 1; i < kdl_frames; ++i)
        for (const auto& e : endpoints) {
            KDL::Frame f;
            fk.JntToCart(q, f, e);
            errors.push_back((f.p - targets[i][e].p).Norm());
        }
    std::printf("KDL TreeIkSolverPos_NR_JL (5 endpoint frames given, base known; %ld frames, %d failed): %.3f ms/frame, "
                "last-frame endpoint error max %.3f mm\n", (long)kdl_frames, failures, 1e3 * theirs, 1e3 * *std::max_element(errors.begin(), errors.end()));
    std::printf("ratio KDL/primctl time per frame: %.1fx\n", theirs / ours);
    return 0;
}
