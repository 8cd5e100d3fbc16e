"""Results as tables: rows of plain values, written as CSV (no extra needed), or as pandas data frames and
Parquet files (the ``tables`` extra: pandas, pyarrow)."""

from __future__ import annotations

import csv
from pathlib import Path


class Tabular:
    """A mixin: ``rows()`` (a list of dicts of scalars) as a data frame, a CSV file or a Parquet file."""

    def rows(self) -> list[dict]:
        raise NotImplementedError

    def to_pandas(self):
        from integrators.base import require  # here: the CLI reads logs without importing JAX

        require("tables", "pandas", what="to_pandas()")
        import pandas

        return pandas.DataFrame(self.rows())

    def write_csv(self, file) -> None:
        """The rows as CSV into an open text file (columns: every key, in order of first appearance)."""
        rows = self.rows()
        writer = csv.DictWriter(file, fieldnames=list(dict.fromkeys(key for row in rows for key in row)))
        writer.writeheader()
        writer.writerows(rows)

    def to_csv(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            self.write_csv(f)
        return path

    def to_parquet(self, path) -> Path:
        from integrators.base import require

        require("tables", "pyarrow", what="to_parquet()")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_pandas().to_parquet(path, index=False)
        return path
