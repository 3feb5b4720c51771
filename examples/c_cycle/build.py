"""Find the generated C cycle of the paper arm's LMT, compile main.c against it, and run it.

python examples/c_cycle/build.py          # prints the header, the library and the gcc line
python examples/c_cycle/build.py --run    # also runs the program
"""

import os
import shlex
import subprocess
import sys
from pathlib import Path

from robotmpc import LMT, Arm, ControllerConfig

arm, cfg = Arm(), ControllerConfig()  # the arm and the layout (horizon, policy) select the library
ctrl = LMT(cfg, arm=arm)  # loads the cycle library through robotmpc's checks, building it on first use
prefix, library, header = ctrl.c_library()  # cycle_<hash> (every symbol's prefix), the .so, its header
directory = library.parent
assert header.is_file() and library.is_file(), f"no build of {prefix} in {directory}"
print(f"header  {header}\nlibrary {library}")

exe = Path("cycle_example").resolve()  # written into the current directory
cmd = [os.environ.get("CC", "gcc"), "-O2", "-std=c99", "-Wall", "-Wextra", f"-I{directory}"]
cmd += [f'-DCYCLE_HEADER="{header.name}"', f"-DPFX={prefix}", str(Path(__file__).with_name("main.c"))]
cmd += [f"-L{directory}", f"-l:{library.name}", f"-Wl,-rpath,{directory}", "-o", str(exe)]
print(shlex.join(cmd))
subprocess.run(cmd, check=True)
if "--run" in sys.argv:
    subprocess.run([str(exe)], check=True)
