import sys, types, subprocess, collections
import numpy as np
from numba import cuda, typeof
from numba import types as nb_types
from numba.cuda import dispatcher
from mmocap.kernels import cuda_kernels
dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=(9, 0))
f32, i32, u32 = np.float32, np.int32, np.uint32
args = (np.zeros((2, 2, 16, 16), f32), np.zeros((8, 10), f32), 40, np.zeros((2, 30, 2), u32), np.zeros((2, 2, 30, 2), u32), np.zeros((2, 2, 8), i32))
sig = nb_types.void(*[typeof(a) for a in args])
for text in sys.argv[1:]:
    v = cuda_kernels.KernelVariant.parse(text)
    k = cuda_kernels.build_kernel(v)
    ptx, _ = cuda.compile_ptx(k.py_func, sig, cc=(9, 0))
    open('/tmp/k.ptx', 'w').write(ptx)
    ops = collections.Counter(line.split()[0] for line in ptx.splitlines() if line.startswith("\t") and line.strip() and not line.strip().startswith('//'))
    extra = ['-maxrregcount', str(v.max_registers)] if v.max_registers else []
    r = subprocess.run(['ptxas', '-arch=sm_90', '-v', '/tmp/k.ptx', '-o', '/tmp/k.cubin'] + extra, capture_output=True, text=True)
    regs = [l for l in r.stderr.splitlines() if 'registers' in l]
    bad = {op: n for op, n in ops.items() if op.startswith(('fma', 'mad.f', 'mad.rn')) or (op.startswith('mul.f') )}
    print(v.label, regs, 'b64 ops', sum(n for op, n in ops.items() if '64' in op), 'popc', {op: n for op, n in ops.items() if 'popc' in op}, 'bad', bad, 'membar/fence', {op:n for op,n in ops.items() if 'membar' in op or 'fence' in op}, 'atom', {op:n for op,n in ops.items() if op.startswith(('atom','red'))})
