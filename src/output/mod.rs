//! Run outputs: the column table shared by every format, a collecting observer, the
//! summary as JSON, the full result as Parquet written as the run goes, and columnar JSON
//! streamed from that Parquet. Knows nothing of HTTP.

mod columns;
mod parquet;
mod stream;
mod study;
mod summary;
mod tables;

pub use self::columns::{
    BOUND_COLUMNS, CLEARANCE_COLUMN, COLUMNS, Column, ColumnSet, DISTURBANCE_COLUMNS,
    ESTIMATE_COLUMNS, FIX_COLUMNS, IMU_COLUMNS, NAVIGATION_COLUMNS, ROTOR_COMMAND_COLUMNS,
    ROTOR_SPEED_COLUMNS, Trajectory, TrajectoryCollector, every_column,
};
pub use self::parquet::{
    NamedColumns, ParquetError, ParquetSink, UNITS_KEY, read_parquet_columns, write_parquet,
};
pub use self::stream::{
    ColumnarDoc, ParquetSource, StreamError, spool_file, write_run_json, write_stacked_json,
    write_stacked_parquet, write_table_json,
};
pub use self::study::{
    Aggregates, LabelColumn, LabelKind, MetricsWriter, StudyRow, long_form, quantile,
    unit_of_metric, unit_of_path, wilson_95,
};
pub use self::summary::{
    Better, BodyDoc, COMPARED_METRICS, ModelDoc, ResultMeta, RunSummaryDoc, TORQUE_COLUMNS,
    metric_value, summary_json, table_metrics,
};
pub use self::tables::{
    ColumnData, ENCODING_KEY, JSON_ENCODING, Table, TableColumn, aligned, cell_text, column_names,
    is_text, read_text_column, run_table, stack_runs,
};
