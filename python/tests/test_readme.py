"""README's "From Python" section runs as written and prints the figure
`mimu eval` gives for the same trial."""

import json
import os
import re
import subprocess
import sys

import pytest

from conftest import BROAD, CLI, SOURCE


def readme_snippet():
    text = (SOURCE / "README.md").read_text()
    section = text.split("\n## From Python", 1)
    if len(section) < 2:
        pytest.skip("README.md has no '## From Python' section")
    body = re.split(r"\n## ", section[1], maxsplit=1)[0]
    block = re.search(r"```python\n(.*?)```", body, re.S)
    assert block, "no ```python block under ## From Python"
    return block.group(1)


def test_readme_from_python_runs_as_written(tmp_path):
    code = readme_snippet()
    # The snippet names the BROAD folder as seen from the repository root
    # (../shared/data/broad): run it in a folder where that path leads there.
    repo = tmp_path / "repo"
    (tmp_path / "shared" / "data").mkdir(parents=True)
    os.symlink(BROAD.resolve(), tmp_path / "shared" / "data" / "broad")
    repo.mkdir()
    # The snippet writes its figure to the temporary folder: make that this one.
    env = dict(os.environ, TMPDIR=str(repo))
    out = subprocess.run([sys.executable, "-c", code], cwd=repo, check=True,
                         capture_output=True, text=True, env=env).stdout
    figures = [f for f in repo.iterdir() if f.suffix in (".png", ".svg")]
    assert figures and all(f.stat().st_size > 10_000 for f in figures), figures
    trial = re.search(r'"\.\./shared/data/broad/([^"]+)"', code).group(1)
    want = json.loads(subprocess.run([CLI, "eval", "-q", "--json", "--filter", "ekf2",
                                      str(BROAD / trial)], check=True, capture_output=True,
                                     text=True).stdout)["trials"][0]["total_rmse_deg"]
    printed = float(re.search(r"([0-9]+\.[0-9]+) deg", out).group(1))
    assert printed == pytest.approx(want, abs=0.006), out
