"""Tables the server sends as Parquet (samples, metrics, aggregates), read with pyarrow and
handed on to pandas or polars with their units. Parquet keeps each column's unit as field
metadata (`unit`), which pandas and polars drop: here it is also `Table.units`, and
`DataFrame.attrs["units"]` in pandas."""

from __future__ import annotations

import io
import json
from typing import Any, Dict



def _pyarrow() -> Any:
    try:
        import pyarrow.parquet as pq
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError("tables need pyarrow: pip install 'quadsim-client[arrow]'") from e
    return pq


class Table:
    """A Parquet body, decoded on demand."""

    def __init__(self, parquet: bytes):
        self.parquet = parquet
        self._arrow: Any = None

    def to_arrow(self) -> Any:
        """A `pyarrow.Table`, units in each field's metadata and the run's provenance
        (scenario, summary, frames) in the schema's."""
        if self._arrow is None:
            self._arrow = _pyarrow().read_table(io.BytesIO(self.parquet))
        return self._arrow

    @property
    def units(self) -> Dict[str, str]:
        """Each column's unit, where it has one (`{"thrust_n": "N", ...}`)."""
        out = {}
        for f in self.to_arrow().schema:
            unit = (f.metadata or {}).get(b"unit")
            if unit is not None:
                out[f.name] = unit.decode()
        return out

    @property
    def metadata(self) -> Dict[str, Any]:
        """The schema's metadata, JSON values decoded (`quadsim.summary`, ...)."""
        out: Dict[str, Any] = {}
        for k, v in (self.to_arrow().schema.metadata or {}).items():
            text = v.decode()
            try:
                out[k.decode()] = json.loads(text)
            except ValueError:
                out[k.decode()] = text
        return out

    def to_pandas(self) -> Any:
        """A pandas DataFrame; `df.attrs["units"]` and `df.attrs["metadata"]` carry what
        pandas would drop."""
        df = self.to_arrow().to_pandas()
        df.attrs["units"] = self.units
        df.attrs["metadata"] = self.metadata
        return df

    def to_polars(self) -> Any:
        """A polars DataFrame (polars keeps no metadata: see `units`)."""
        import polars as pl

        return pl.from_arrow(self.to_arrow())

    def __len__(self) -> int:
        return int(self.to_arrow().num_rows)

    def __repr__(self) -> str:
        return f"Table({len(self.parquet)} bytes of Parquet)"
