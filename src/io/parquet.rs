//! The corpus's Parquet tables (schemas in `schemas/tables.md`).
//!
//! Each table is built column by column with an explicit arrow schema and
//! written in one place ([`write_parquet`]), Snappy-compressed, with a
//! fixed `created_by` so that the bytes depend only on the data.

use crate::error::{Error, Result};
use arrow::array::{
    ArrayRef, BooleanArray, Float32Array, Float64Array, RecordBatch, StringArray, UInt32Array,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::Path;
use std::sync::Arc;

/// A column under construction.
pub enum Column {
    /// UTF-8 strings.
    Str(Vec<String>),
    /// Nullable UTF-8 strings.
    OptStr(Vec<Option<String>>),
    /// u32.
    U32(Vec<u32>),
    /// Nullable u32.
    OptU32(Vec<Option<u32>>),
    /// f64.
    F64(Vec<f64>),
    /// Nullable f64.
    OptF64(Vec<Option<f64>>),
    /// f32.
    F32(Vec<f32>),
    /// Nullable f32.
    OptF32(Vec<Option<f32>>),
    /// bool.
    Bool(Vec<bool>),
}

impl Column {
    fn data_type(&self) -> (DataType, bool) {
        match self {
            Column::Str(_) => (DataType::Utf8, false),
            Column::OptStr(_) => (DataType::Utf8, true),
            Column::U32(_) => (DataType::UInt32, false),
            Column::OptU32(_) => (DataType::UInt32, true),
            Column::F64(_) => (DataType::Float64, false),
            Column::OptF64(_) => (DataType::Float64, true),
            Column::F32(_) => (DataType::Float32, false),
            Column::OptF32(_) => (DataType::Float32, true),
            Column::Bool(_) => (DataType::Boolean, false),
        }
    }

    fn array(self) -> ArrayRef {
        match self {
            Column::Str(v) => Arc::new(StringArray::from(v)),
            Column::OptStr(v) => Arc::new(StringArray::from(v)),
            Column::U32(v) => Arc::new(UInt32Array::from(v)),
            Column::OptU32(v) => Arc::new(UInt32Array::from(v)),
            Column::F64(v) => Arc::new(Float64Array::from(v)),
            Column::OptF64(v) => Arc::new(Float64Array::from(v)),
            Column::F32(v) => Arc::new(Float32Array::from(v)),
            Column::OptF32(v) => Arc::new(Float32Array::from(v)),
            Column::Bool(v) => Arc::new(BooleanArray::from(v)),
        }
    }
}

/// A table: named columns of equal length.
#[derive(Default)]
pub struct Table {
    columns: Vec<(String, Column)>,
}

impl Table {
    /// An empty table.
    pub fn new() -> Self {
        Table::default()
    }

    /// Adds a column.
    pub fn col(mut self, name: &str, c: Column) -> Self {
        self.columns.push((name.to_string(), c));
        self
    }

    /// The arrow record batch.
    pub fn batch(self) -> Result<RecordBatch> {
        let fields: Vec<Field> = self
            .columns
            .iter()
            .map(|(n, c)| {
                let (t, null) = c.data_type();
                Field::new(n, t, null)
            })
            .collect();
        let schema = Arc::new(Schema::new(fields));
        let arrays: Vec<ArrayRef> = self.columns.into_iter().map(|(_, c)| c.array()).collect();
        RecordBatch::try_new(schema, arrays).map_err(|e| Error::output("table", e.to_string()))
    }
}

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("facecorpus {}", env!("CARGO_PKG_VERSION")))
        .build()
}

/// Writes record batches (one row group each) sharing a schema to `path`, atomically.
pub fn write_parquet(
    path: &Path,
    batches: impl IntoIterator<Item = Result<RecordBatch>>,
) -> Result<()> {
    let mut it = batches.into_iter().peekable();
    let first = match it.peek() {
        Some(Ok(b)) => b.schema(),
        Some(Err(_)) => return it.next().map(|r| r.map(|_| ())).unwrap_or(Ok(())),
        None => {
            return Err(Error::output(
                path.display().to_string(),
                "no rows to write",
            ))
        }
    };
    let mut buf = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut buf, first, Some(props()))
            .map_err(|e| Error::output(path.display().to_string(), e.to_string()))?;
        for b in it {
            let b = b?;
            w.write(&b)
                .map_err(|e| Error::output(path.display().to_string(), e.to_string()))?;
            w.flush()
                .map_err(|e| Error::output(path.display().to_string(), e.to_string()))?;
        }
        w.close()
            .map_err(|e| Error::output(path.display().to_string(), e.to_string()))?;
    }
    crate::io::write_atomic(path, &buf)
}

/// Streams row groups into a Parquet file written at `path` on [`finish`](Self::finish).
pub struct ParquetStream {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    writer: Option<ArrowWriter<std::fs::File>>,
}

impl ParquetStream {
    /// Starts a stream to `path` (written to a temporary name first).
    pub fn new(path: &Path) -> Self {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        ParquetStream {
            path: path.to_path_buf(),
            tmp: path.with_file_name(format!(".{name}.tmp{}", std::process::id())),
            writer: None,
        }
    }

    /// Appends a batch as one row group.
    pub fn write(&mut self, b: RecordBatch) -> Result<()> {
        let err = |e: parquet::errors::ParquetError| {
            Error::output(self.path.display().to_string(), e.to_string())
        };
        if self.writer.is_none() {
            if let Some(d) = self.tmp.parent() {
                std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
            }
            let f = std::fs::File::create(&self.tmp).map_err(|e| Error::io(&self.tmp, e))?;
            self.writer = Some(ArrowWriter::try_new(f, b.schema(), Some(props())).map_err(err)?);
        }
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| Error::output("parquet", "no writer"))?;
        w.write(&b).map_err(err)?;
        w.flush().map_err(err)
    }

    /// Closes the file and renames it into place. Returns false when no batch was written.
    pub fn finish(self) -> Result<bool> {
        match self.writer {
            None => Ok(false),
            Some(w) => {
                w.close()
                    .map_err(|e| Error::output(self.path.display().to_string(), e.to_string()))?;
                std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
                Ok(true)
            }
        }
    }
}
