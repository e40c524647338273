"""Gaze under unrestrained head movements (thesis Appendix C) and Donders' surfaces.

Public API (see the modules for equations and units):

geometry     table_to_ground_matrix, table_to_ground, ground_to_table, fick_rotation,
             fick_angles_from_matrix, head_fick_angles, head_rotation, hold_matrix,
             corrected_head_rotation, eye_centres, eye_in_head_direction, pupil_from_direction,
             line_of_sight, vergence_point, table_intersection, angle_between, compute_gaze
calibration  fit_calibration, CalibrationResult, EyeCalibration, calibration_for_time,
             calibration_drift, calibration_rows, calibration_samples (Fig. C.4 data)
validation   validate_gaze, gaze_errors, table_c1, table_c2
donders      donders_quaternions, fit_donders, fit_donders_by_group, donders_torsion,
             donders_residuals
metrics      flight_gaze_metrics, gaze_puck_angle
"""

from .calibration import (
    CalibrationResult,
    EyeCalibration,
    calibration_drift,
    calibration_for_time,
    calibration_rows,
    calibration_samples,
    fit_calibration,
    target_in_head,
)
from .donders import (
    COEFF_NAMES,
    donders_quaternions,
    donders_residuals,
    donders_table,
    donders_torsion,
    fit_donders,
    fit_donders_by_group,
)
from .geometry import (
    angle_between,
    compute_gaze,
    corrected_head_rotation,
    corrected_points,
    direction_fick_angles,
    eye_centres,
    eye_in_head_angles,
    eye_in_head_direction,
    fick_angles_from_matrix,
    fick_rotation,
    ground_to_table,
    head_axes,
    head_fick_angles,
    head_rotation,
    hold_matrix,
    line_of_sight,
    pupil_from_direction,
    table_intersection,
    table_to_ground,
    table_to_ground_matrix,
    unit,
    vergence_point,
)
from .metrics import angular_velocity, flight_gaze_metrics, gaze_puck_angle
from .validation import gaze_errors, table_c1, table_c2, validate_gaze

__all__ = [n for n in dir() if not n.startswith("_")]
