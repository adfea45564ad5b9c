# The numbers of Cano et al., "Parallelization Strategies for Markerless Human Motion Capture"
# (Journal of Real-Time Image Processing), typed in from the paper: the one copy of them that
# scripts/paper_tables.py writes into docs/paper.md and the tests read. A number is edited here,
# never on the page (python scripts/paper_tables.py rewrites the page from this file).
hardware: Intel Core i7-3820 (4 cores, 3.6 GHz) and NVIDIA GTX 690 GPUs
cameras: 7
seeds: 10
vertices: [27393, 20544, 13695]
evaluations: [500, 1500, 3000, 5000]
recommended: {vertices: 27393, evaluations: 1500}  # section 6.3, from Fig. 4

# Table 3: mean error (Eq. 8) in metres as printed, one list per sequence, the columns the
# 12 configurations, vertices outermost (27393, 20544, 13695), evaluations inside (500 .. 5000).
table3:
  errors_m:
    S1 gestures: [0.0323, 0.0317, 0.0318, 0.0310, 0.0377, 0.0390, 0.0371, 0.0381, 0.0387, 0.0386, 0.0392, 0.0394]
    S1 walking: [0.0830, 0.0486, 0.0447, 0.0428, 0.0742, 0.0541, 0.0428, 0.0467, 0.0642, 0.0550, 0.0437, 0.0442]
    S2 gestures: [0.0784, 0.0571, 0.0498, 0.0500, 0.0833, 0.0750, 0.0669, 0.0673, 0.0828, 0.0714, 0.0730, 0.0599]
    S2 walking: [0.0696, 0.0508, 0.0376, 0.0372, 0.0716, 0.0437, 0.0383, 0.0354, 0.0640, 0.0479, 0.0504, 0.0378]
    S3 gestures: [0.0468, 0.0379, 0.0373, 0.0372, 0.0609, 0.0393, 0.0412, 0.0393, 0.0613, 0.0400, 0.0400, 0.0397]
    S3 walking: [0.1118, 0.0730, 0.0682, 0.0665, 0.1179, 0.0799, 0.0690, 0.0675, 0.1125, 0.0981, 0.0811, 0.0787]
  average_m: [0.0703, 0.0499, 0.0449, 0.0441, 0.0743, 0.0552, 0.0492, 0.0490, 0.0706, 0.0585, 0.0546, 0.0500]
  friedman_ranks: [9.50, 4.83, 2.83, 1.50, 10.67, 7.33, 4.83, 4.50, 10.50, 8.00, 7.50, 6.00]

# Table 1: ms to process a frame ("frame": evaluating the solutions plus CMA-ES) and to evaluate
# the solutions ("solutions"), per strategy; the speed-ups printed in brackets are naive / strategy.
table1:
  strategies: [CPU naive, CPU SSE, CPU threads, CPU threads+SSE, 1 GPU, 2 GPUs, 4 GPUs]
  rows:
    - {vertices: 27393, evaluations: 500, frame: [2061, 1080, 638, 332, 90, 56, 37], solutions: [2046, 1065, 623, 318, 80, 45, 26]}
    - {vertices: 27393, evaluations: 1500, frame: [6195, 3228, 1840, 941, 258, 148, 92], solutions: [6141, 3173, 1787, 887, 235, 125, 69]}
    - {vertices: 27393, evaluations: 3000, frame: [12188, 6293, 3667, 1869, 514, 293, 179], solutions: [12076, 6184, 3556, 1767, 470, 249, 135]}
    - {vertices: 27393, evaluations: 5000, frame: [20569, 10491, 6174, 3119, 852, 484, 294], solutions: [20387, 10292, 5979, 2941, 782, 414, 224]}
    - {vertices: 20544, evaluations: 500, frame: [2011, 1011, 562, 283, 81, 49, 33], solutions: [1996, 996, 547, 268, 70, 38, 22]}
    - {vertices: 20544, evaluations: 1500, frame: [5995, 2982, 1702, 858, 235, 134, 84], solutions: [5943, 2930, 1649, 801, 212, 111, 61]}
    - {vertices: 20544, evaluations: 3000, frame: [11984, 5909, 3391, 1690, 452, 254, 158], solutions: [11883, 5795, 3272, 1586, 408, 210, 114]}
    - {vertices: 20544, evaluations: 5000, frame: [20051, 9870, 5647, 2799, 747, 419, 259], solutions: [19857, 9687, 5450, 2614, 678, 350, 190]}
    - {vertices: 13695, evaluations: 500, frame: [1706, 825, 475, 226, 71, 42, 29], solutions: [1692, 810, 461, 210, 60, 31, 18]}
    - {vertices: 13695, evaluations: 1500, frame: [5128, 2441, 1419, 672, 210, 118, 75], solutions: [5072, 2386, 1366, 621, 187, 95, 53]}
    - {vertices: 13695, evaluations: 3000, frame: [10150, 4826, 2832, 1341, 413, 230, 145], solutions: [10032, 4711, 2721, 1224, 369, 186, 101]}
    - {vertices: 13695, evaluations: 5000, frame: [17002, 8029, 4713, 2203, 637, 351, 222], solutions: [16810, 7834, 4536, 2006, 561, 280, 152]}

# Table 2: ms to project the model and compute the XOR once, in one view (transfers included).
table2:
  - {method: CPU, projection: 0.27533, xor: 0.27129, total: 0.54662, speedup: null}
  - {method: CPU SSE, projection: 0.23171, xor: 0.02872, total: 0.26043, speedup: 2.10}
  - {method: OpenGL, projection: 0.17992, xor: 0.05925, total: 0.23917, speedup: 2.29}
  - {method: CPU threads, projection: 0.07024, xor: 0.07010, total: 0.14034, speedup: 3.90}
  - {method: CPU threads+SSE, projection: 0.06487, xor: 0.00820, total: 0.07307, speedup: 7.48}
  - {method: 1 GPU, projection: 0.01796, xor: 0.00269, total: 0.02065, speedup: 26.47}
  - {method: 2 GPUs, projection: 0.00908, xor: 0.00136, total: 0.01044, speedup: 52.38}
  - {method: 4 GPUs, projection: 0.00458, xor: 0.00068, total: 0.00526, speedup: 103.91}

# Fig. 3: frames per second at 27,393 vertices and 500 evaluations.
fig3_fps: {GPUs: 27.3, CPU naive: 0.5, CPU threads+SSE: 3.0}
