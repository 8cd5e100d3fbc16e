"""The README's Python example runs as printed."""

import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def test_the_python_example_runs(tmp_path, monkeypatch):
    (code,) = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 -- the project's own README
    assert abs(namespace["study"].fit.value - 6) < 0.35
    assert (tmp_path / "kepler.csv").read_text().startswith("integrator,h,steps")
    assert len(list((tmp_path / "logs").glob("*.mcap"))) == 2
