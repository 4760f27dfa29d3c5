"""Tables the server sends as Parquet (samples, metrics, aggregates), read with pyarrow and
handed on to pandas or polars with their units. Each file says its columns' units twice:
as a JSON object under the file's key-value metadata key `quadsim.units` (which any
Parquet reader sees: polars, DuckDB's `parquet_kv_metadata`) and as each Arrow field's
`unit`. Data frames drop both: here they are `Table.units`, `DataFrame.attrs["units"]`
in pandas, a `units` attribute on the polars frame `to_polars` returns, and
`read_units(path)` for a file read by anything else."""

from __future__ import annotations

import html
import io
import json
import os
from typing import Any, Dict, Union

#: The file key-value metadata key holding `{column: unit}` as JSON.
UNITS_KEY = "quadsim.units"



def _pyarrow() -> Any:
    try:
        import pyarrow.parquet as pq
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError("tables need pyarrow: pip install 'quadsim-client[arrow]'") from e
    return pq


def _units_of(schema: Any) -> Dict[str, str]:
    """`{column: unit}` of an Arrow schema: the file's `quadsim.units`, else (files of an
    older server) each field's `unit`."""
    raw = (schema.metadata or {}).get(UNITS_KEY.encode())
    if raw is not None:
        return dict(json.loads(raw))
    out = {}
    for f in schema:
        unit = (f.metadata or {}).get(b"unit")
        if unit is not None:
            out[f.name] = unit.decode()
    return out


def read_units(source: Union[str, "os.PathLike[str]", bytes]) -> Dict[str, str]:
    """Each column's unit in a Parquet file quadsim wrote (a path, or its bytes), read from
    the footer alone: for frames that keep no metadata (`pl.read_parquet(path)`)."""
    pq = _pyarrow()
    if isinstance(source, (bytes, bytearray)):
        source = io.BytesIO(source)  # type: ignore[assignment]
    return _units_of(pq.read_schema(source))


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
        return _units_of(self.to_arrow().schema)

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
        """A polars DataFrame with the units as its `units` attribute (polars keeps no
        metadata, so a frame derived from it has none: keep `Table.units`)."""
        import polars as pl

        df = pl.from_arrow(self.to_arrow())
        df.units = self.units
        return df

    def __len__(self) -> int:
        return int(self.to_arrow().num_rows)

    def __repr__(self) -> str:
        t = self.to_arrow()
        return f"Table({t.num_rows} rows × {t.num_columns} columns, {len(self.parquet)} bytes of Parquet)"

    def _repr_html_(self) -> str:
        """Notebooks: the first rows, each column headed by its name and unit."""
        t = self.to_arrow()
        units = self.units
        head = t.slice(0, _HTML_ROWS).to_pylist()
        cells = "".join(
            f"<th>{html.escape(c)}<br><small>{html.escape(units.get(c, ''))}</small></th>" for c in t.column_names
        )
        rows = "".join(
            "<tr>" + "".join(f"<td>{html.escape(_cell(r[c]))}</td>" for c in t.column_names) + "</tr>" for r in head
        )
        more = f"<p>{t.num_rows} rows × {t.num_columns} columns</p>"
        return f'<div style="overflow-x:auto"><table><tr>{cells}</tr>{rows}</table></div>{more}'


#: Rows a notebook shows of a table.
_HTML_ROWS = 10


def _cell(v: Any) -> str:
    """A cell as text: integers whole, floats to six significant digits."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
