#pragma once
// Anatomical joint centres of the legs, as Plug-in Gait (Vicon's clinical gait model, which most gait labs run)
// places them in a static trial from its markers and the subject's measurements. A static pose cannot locate a
// joint by its motion: the hip centre, a thigh's twist and its wand's place are one unknown there, and what
// fixes them is this anatomical rule, which the lab's own model applied to the same trial.
//
//  - Pelvis frame: origin midway between the anterior iliac spines (LASI, RASI), y towards the left one, x
//    forward (from the posterior spines' midpoint, made perpendicular to y), z = x cross y (up).
//  - Hip centres: with the leg length measured, Davis, Ounpuu, Tyburski and Gage (Hum. Mov. Sci. 10, 1991) as
//    Plug-in Gait applies it (the mean leg length L, the ASIS-trochanter distance d and half the inter-ASIS
//    distance a): C = 0.115 L - 15.3 mm, theta = 0.5 rad, beta = 0.314 rad, r the marker radius:
//      x = C cos(theta) sin(beta) - (d + r) cos(beta),  y = +-(a - C sin(theta)),
//      z = -(d + r) sin(beta) - C cos(theta) cos(beta);
//    d, when not measured, 0.1288 L - 48.56 mm (Plug-in Gait's), a from the markers when not measured. Without a
//    leg length, Harrington, Morris, Engelbrecht, Wilson and Yang (J. Biomech. 40, 2007) from the pelvis width
//    PW (inter-ASIS) and depth PD (ASIS to PSIS midpoints) alone: x = -0.24 PD - 9.9, y = +-(0.33 PW + 7.3),
//    z = -0.30 PW - 10.9 mm.
//  - Knee and ankle centres: Plug-in Gait's chord function: the centre J of a joint lies in the plane of the
//    proximal centre P, the wand marker W and the lateral marker K (LKNE, LANK), on the far side of line KP
//    from the wand, at delta = width / 2 + r from K, with the angle PJK right (J on the circle over KP).
#include <Eigen/Core>

#include "primctl/common/types.hpp"

namespace primctl::kinematics {

// A subject's measurements as a lab takes them for Plug-in Gait (mm; 0: not measured).
struct LegMeasurements {
    double leg_length_mm = 0;       // ASIS to medial malleolus
    double asis_trochanter_mm = 0;  // ASIS to the greater trochanter, perpendicular to the leg
    double knee_width_mm = 0;       // across the femoral epicondyles
    double ankle_width_mm = 0;      // across the malleoli
};

struct LegCentreSettings {
    double inter_asis_mm = 0;  // 0: from the markers
    LegMeasurements left, right;
    double marker_diameter_mm = 14.0;
    // Widths when the subject's are not measured: adults' typical (a knee 10.5 cm across its epicondyles, an
    // ankle 7 cm across its malleoli).
    double default_knee_width_mm = 105.0;
    double default_ankle_width_mm = 70.0;
};

// One frame's markers (metres, any frame), NaN where missing.
struct LegMarkers {
    Eigen::Vector3d thigh, knee, tibia, ankle;  // LTHI, LKNE, LTIB, LANK (or the right ones)
};
struct PelvisMarkers {
    Eigen::Vector3d left_asis, right_asis, left_psis, right_psis;
};

struct LegCentres {
    Eigen::Vector3d hip, knee, ankle;  // NaN where the markers do not give them
};

// The pelvis frame (columns x forward, y left, z up) of the markers.
Eigen::Matrix3d pelvis_axes(const PelvisMarkers& pelvis);

// The centres of the left (left = true) or right leg, metres, in the markers' frame.
LegCentres leg_centres(const PelvisMarkers& pelvis, const LegMarkers& leg, bool left,
                       const LegCentreSettings& settings = {});

// The same for every frame of a trial: frames n x 24, row t = (LASI, RASI, LPSI, RPSI, THI, KNE, TIB, ANK) of
// the leg, x y z each (metres, NaN missing); returns n x 9: (hip, knee, ankle) centres, NaN where not given.
RowMatrix leg_centres(const Eigen::Ref<const RowMatrix>& frames, bool left, const LegCentreSettings& settings = {});

// Plug-in Gait's chord function: the centre of a joint from the wand marker, the proximal centre and the
// lateral marker, delta from the lateral one.
Eigen::Vector3d chord_centre(const Eigen::Vector3d& wand, const Eigen::Vector3d& proximal,
                             const Eigen::Vector3d& lateral, double delta);

}  // namespace primctl::kinematics
