"""The README's Python examples, pasted into plain scripts, run to the end in a fresh process.

Every indented block of README.md that starts with ``import hypoid_jax as hj`` is one
example. The study example spawns worker processes: as pasted it has no
``if __name__ == "__main__":`` guard, which under spawn used to make every worker re-run
the script, die and be replaced, forever; the time limit turns such a hang into a failure.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
LIMIT_S = 300


def examples() -> list[str]:
    blocks, current = [], None
    for line in README.read_text(encoding="utf-8").splitlines():
        if current is None:
            if line == "    import hypoid_jax as hj":
                current = [line]
        elif line.startswith("    ") or line == "":
            current.append(line)
        else:
            blocks.append(textwrap.dedent("\n".join(current)).strip() + "\n")
            current = None
    return blocks


def run_script(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=LIMIT_S,
    )


def _ids():
    return [f"{i}-{'study' if 'run_study' in code else 'api'}" for i, code in enumerate(examples())]


def test_the_readme_has_the_api_and_the_study_examples():
    codes = examples()
    assert any("run_study" in c for c in codes) and any("find_orbit" in c for c in codes)


@pytest.mark.parametrize("code", examples(), ids=_ids())
def test_readme_example_runs_as_pasted(tmp_path, code):
    done = run_script(tmp_path, code)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_readme_study_example_runs_under_a_main_guard(tmp_path):
    (code,) = [c for c in examples() if "run_study" in c]
    guarded = 'if __name__ == "__main__":\n' + textwrap.indent(code, "    ")
    done = run_script(tmp_path, guarded)
    assert done.returncode == 0, done.stderr[-3000:]
