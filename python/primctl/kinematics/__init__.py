"""Body models (URDF), marker sets, and the bridges between joint-angle files and the C++ kinematics."""
