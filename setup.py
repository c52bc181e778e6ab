"""Build hook: fill numba's cache while the package is built (everything else is in pyproject.toml).

The first `armnav run` used to spend most of a minute compiling the Rodas4 kernel. Here the
build runs `armnav.warmup` (the commands' own code on small inputs) against the built package,
so that the wheel carries numba's cache beside the sources; numba keys that cache by each
source file's content (numba 0.68 does; older ones use its mtime and recompile), the numba and Python versions and the CPU, so after
`pip install .` on this machine the first run loads it instead of compiling. Elsewhere (a wheel
built on another CPU, another numba) numba ignores it and compiles on first use, as before.
Set ARMNAV_NO_WARMUP=1 to skip it (the build is then as fast as a plain one). A failure here is
never a build failure: the cache then fills on first use.
"""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class build_py_with_warmup(build_py):
    def run(self):
        super().run()
        if os.environ.get("ARMNAV_NO_WARMUP"):
            return
        # an editable install runs the sources in place: fill their cache (src/armnav/**/__pycache__)
        root = Path("src").resolve() if getattr(self, "editable_mode", False) else Path(self.build_lib).resolve()
        if not (root / "armnav" / "warmup.py").is_file():
            return
        # keep what PYTHONPATH holds: an isolated build reaches its numpy/scipy/numba through it
        path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
        env = dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg")
        env.pop("NUMBA_CACHE_DIR", None)   # the cache must land beside the sources
        env.pop("NUMBA_DISABLE_JIT", None)
        print("armnav: compiling the simulation code into the package (about a minute on 2 cores; "
              "ARMNAV_NO_WARMUP=1 skips it)", file=sys.stderr, flush=True)
        try:
            subprocess.run([sys.executable, "-m", "armnav.warmup"], env=env, cwd=str(root), timeout=1800, check=False)
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"armnav: warm-up skipped ({exc}); the first run compiles instead", file=sys.stderr)


setup(cmdclass={"build_py": build_py_with_warmup})
