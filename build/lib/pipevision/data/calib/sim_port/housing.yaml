# pipevision flat-port housing: lenses calibrated in air, ports (docs/calibration.md)
model: flat_port
T_right_left:
- [0.9999800000933333, -0.002011981277384699, -0.005995944018820569, -0.2799993699796069]
- [0.0019879813893845842, 0.9999900000466664, -0.00400596263876931, -0.002562623733073818]
- [0.006003943981487274, 0.003993962694769251, 0.9999740001213332, -0.0001891312400263896]
- [0.0, 0.0, 0.0, 1.0]
left:
  lens:
    camera_name: left
    image_width: 1292
    image_height: 964
    camera_matrix: [861.4232209737828, 0.0, 648.4, 0.0, 860.8239700374533, 479.1,
      0.0, 0.0, 1.0]
    distortion_model: plumb_bob
    distortion_coefficients: [-0.052, 0.021, 0.0004, -0.0003, 0.0]
  port:
    d0_m: 0.03
    normal: [0.011997786612536148, -0.014997233265670186, 0.999815551044679]
    thickness_m: 0.01
    n_glass: 1.49
    n_water: 1.335
right:
  lens:
    camera_name: right
    image_width: 1292
    image_height: 964
    camera_matrix: [863.1460674157303, 0.0, 641.7, 0.0, 862.6217228464419, 484.6,
      0.0, 0.0, 1.0]
    distortion_model: plumb_bob
    distortion_coefficients: [-0.048, 0.019, -0.0002, 0.0005, 0.0]
  port:
    d0_m: 0.025
    normal: [-0.009999180100846218, 0.007999344080676974, 0.9999180100846218]
    thickness_m: 0.01
    n_glass: 1.49
    n_water: 1.335
