image_width: 1024
image_height: 768
camera_name: xcd_x710cr
camera_matrix:
  rows: 3
  cols: 3
  data: [2580.6451612903224, 0.0, 511.5, 0.0, 2580.6451612903224, 383.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.08, 0.12, 0.0005, -0.0003, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [2580.6451612903224, 0.0, 511.5, 0.0, 0.0, 2580.6451612903224, 383.5, 0.0, 0.0, 0.0, 1.0, 0.0]
