%YAML:1.0
---
# The simulated webcam at 640x480: camera-sim-480p.yaml's K (the 720p C930e model, f = 730 px
# at 720 rows, scaled to 480 rows) with the lens of camera-sim-720p-c930e.yaml (k1 = 0.1,
# k2 = -0.1 in normalized coordinates, the same lens; see that file for where the numbers come
# from). The widest ray, at the corners (r = 0.82), is well inside the range where this lens
# does not fold. Used by the small oblique marker's accuracy test
# (services/detector/stage/tests/offline_tracking.rs). OpenCV calibration format.
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 486.667, 0., 320., 0., 486.667, 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.1, -0.1, 0., 0., 0. ]
