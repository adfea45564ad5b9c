# Search bounds for the 51 pose parameters, relative to the rest pose (the mesh's A-pose).
# Rotations in degrees about each joint's local axes (see mmocap/skeleton.py); an axis that is
# not listed is not a degree of freedom and stays 0. Translations are the Root pivot in metres.
# Sign conventions (tested in tests/test_skeleton.py and tests/test_body.py):
#   knee Rx > 0 bends the knee (heel moves back), hip Rx < 0 swings the thigh forward,
#   elbow Rz > 0 bends the elbow (the rest pose is already bent ~47 deg: Rz = -47 straightens it), Root Rz turns the whole body about the vertical axis
#   (kept wide so a subject walking a circle never meets the bound).
translation:
  Tx: [-6.0, 6.0]
  Ty: [-6.0, 6.0]
  Tz: [0.3, 2.5]
rotation:
  Root:        {Rx: [-60, 60],   Ry: [-60, 60],   Rz: [-720, 720]}
  BottomSpine: {Rx: [-30, 45],   Ry: [-30, 30],   Rz: [-40, 40]}
  UpperSpine:  {Rx: [-30, 45],   Ry: [-30, 30],   Rz: [-40, 40]}
  Neck:        {Rx: [-50, 50],   Ry: [-45, 45],   Rz: [-70, 70]}
  LShoulder:   {Rx: [-90, 90],   Ry: [-130, 130], Rz: [-130, 130]}
  LElbow:      {Rz: [-50, 105]}
  LWrist:      {Ry: [-60, 60],   Rz: [-80, 80]}
  RShoulder:   {Rx: [-90, 90],   Ry: [-130, 130], Rz: [-130, 130]}
  RElbow:      {Rz: [-50, 105]}
  RWrist:      {Ry: [-60, 60],   Rz: [-80, 80]}
  LHip:        {Rx: [-120, 45],  Ry: [-50, 50],   Rz: [-50, 50]}
  LKnee:       {Rx: [-5, 150]}
  LAnkle:      {Rx: [-45, 45],   Ry: [-35, 35]}
  RHip:        {Rx: [-120, 45],  Ry: [-50, 50],   Rz: [-50, 50]}
  RKnee:       {Rx: [-5, 150]}
  RAnkle:      {Rx: [-45, 45],   Ry: [-35, 35]}
