"""README.md's Python example, run as written (the block after its readme-example marker)."""
import os
import pathlib
import re
import subprocess
import sys


def readme_block(marker, language):
    text = pathlib.Path(os.environ["FEWHA_README"]).read_text()
    after = text.split(f"<!-- readme-example: {marker} -->", 1)[1]
    return re.search(rf"```{language}\n(.*?)```", after, re.S).group(1)


def test_readme_python_example_runs(tmp_path):
    code = readme_block("python", "python")
    assert len(code.strip().splitlines()) <= 10
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    assert "commands" in run.stdout
