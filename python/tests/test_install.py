# `import msol` without PYTHONPATH: scripts/python_path.sh (run by scripts/setup.sh) writes a .pth file naming the
# build's python/ folder into the site folder of Debian's /usr/bin/python3, which that python3 reads at start.
import os
import subprocess
from pathlib import Path

import msol
from conftest import SOURCE_DIR

DEBIAN_PYTHON = "/usr/bin/python3"


def test_the_pth_file_makes_debians_python3_import_this_build_without_pythonpath(tmp_path):
    build_python = Path(msol.__file__).resolve().parents[1]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([str(SOURCE_DIR / "scripts" / "python_path.sh"), str(build_python.parent), str(tmp_path)],
                   check=True, capture_output=True, text=True, env=env)
    assert (tmp_path / "msol.pth").read_text().strip() == str(build_python)
    # A site folder's .pth files are read as Python reads its own at start (site.addsitedir).
    r = subprocess.run([DEBIAN_PYTHON, "-c", f"import site; site.addsitedir({str(tmp_path)!r}); import msol; "
                        "print(msol.__file__)"], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve().parents[1] == build_python


def test_the_default_site_folder_is_one_debians_python3_reads_at_start():
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([DEBIAN_PYTHON, "-c", "import site, sys; print(site.getsitepackages()[0] in sys.path)"],
                       capture_output=True, text=True, env=env)
    assert r.stdout.strip() == "True", r.stdout + r.stderr
