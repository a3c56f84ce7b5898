//! The per-point results schema (version 1, see `docs/schema.md`) as this crate reads it, and the
//! atlas schema it writes (the results columns, `source_file`, then the derived flow-curve columns).
//!
//! The reader is written against the documented contract, not against the writer's code, so a
//! part file written by any tool (pyarrow included) that follows the schema is accepted.

use std::sync::Arc;

use arrow::datatypes::{DataType, Field, Schema, SchemaRef};

/// The only results schema version this atlas reads.
pub const SCHEMA_VERSION: &str = "1";
/// Key-value metadata key holding the schema version on every part file.
pub const KEY_SCHEMA_VERSION: &str = "sweep.schema_version";
/// Key-value metadata key: version of the code that computed the points.
pub const KEY_CODE_VERSION: &str = "sweep.code_version";
/// Key-value metadata key: the grid's `name`.
pub const KEY_GRID_NAME: &str = "sweep.grid_name";
/// Key-value metadata key: the grid file text.
pub const KEY_GRID_YAML: &str = "sweep.grid_yaml";
/// Version of the atlas layout (columns, derived-column definitions). Bumping it forces a full
/// rebuild of existing atlases.
pub const ATLAS_VERSION: &str = "1";

/// Models a point may name.
pub const MODELS: [&str; 3] = ["meanfield", "meanfield_ext", "dem"];
/// Statuses a point may have.
pub const STATUSES: [&str; 3] = ["ok", "not_steady", "failed"];

/// Arrow type of a results column, as the schema defines it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColType {
    /// Utf8 (LargeUtf8 and Utf8View are accepted on read and converted).
    Str,
    /// Float64.
    F64,
    /// Int64.
    I64,
    /// Boolean.
    Bool,
}

impl ColType {
    /// The Arrow type written to the atlas.
    pub fn data_type(self) -> DataType {
        match self {
            ColType::Str => DataType::Utf8,
            ColType::F64 => DataType::Float64,
            ColType::I64 => DataType::Int64,
            ColType::Bool => DataType::Boolean,
        }
    }

    /// Whether a part-file column of type `dt` can be read as this type without loss.
    pub fn accepts(self, dt: &DataType) -> bool {
        match self {
            ColType::Str => matches!(
                dt,
                DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View
            ),
            other => *dt == other.data_type(),
        }
    }
}

/// One column of the results schema: name, type, nullable.
#[derive(Clone, Copy, Debug)]
pub struct Col {
    pub name: &'static str,
    pub ty: ColType,
    pub nullable: bool,
}

const fn col(name: &'static str, ty: ColType, nullable: bool) -> Col {
    Col { name, ty, nullable }
}

/// The results schema version 1, in its documented column order.
pub const RESULT_COLUMNS: [Col; 27] = [
    col("point_id", ColType::Str, false),
    col("sweep", ColType::Str, false),
    col("model", ColType::Str, false),
    col("P_over_Pstar", ColType::F64, false),
    col("b_tilde", ColType::F64, false),
    col("delta_L", ColType::F64, false),
    col("I", ColType::F64, false),
    col("mu_dry", ColType::F64, false),
    col("mu_lub_inf", ColType::F64, false),
    col("mu", ColType::F64, true),
    col("phi", ColType::F64, true),
    col("mu_p_eff", ColType::F64, true),
    col("status", ColType::Str, false),
    col("error", ColType::Str, true),
    col("wall_time_s", ColType::F64, false),
    col("mu_stderr", ColType::F64, true),
    col("phi_stderr", ColType::F64, true),
    col("I_measured", ColType::F64, true),
    col("strain", ColType::F64, true),
    col("steps", ColType::I64, true),
    col("n_particles", ColType::I64, true),
    col("steady", ColType::Bool, true),
    col("pressure_Pa", ColType::F64, true),
    col("diameter_m", ColType::F64, true),
    col("contact_alpha", ColType::F64, true),
    col("contact_beta", ColType::F64, true),
    col("contact_peak", ColType::F64, true),
];

/// The results columns, in order.
pub fn result_columns() -> &'static [Col] {
    &RESULT_COLUMNS
}

/// Column added by the atlas: the part file a row came from, relative to the results directory,
/// with `/` separators.
pub const SOURCE_FILE: &str = "source_file";

/// Derived per-flow-curve columns, repeated on every row of the curve (see `docs/atlas.md`).
pub const DERIVED_COLUMNS: [Col; 11] = [
    col("curve_id", ColType::Str, false),
    col("curve_points", ColType::I64, false),
    col("mu_monotone", ColType::Bool, true),
    col("weakening_I_min", ColType::F64, true),
    col("weakening_I_max", ColType::F64, true),
    col("weakening_drop", ColType::F64, true),
    col("I_quasistatic", ColType::F64, true),
    col("mu_quasistatic", ColType::F64, true),
    col("phi_quasistatic", ColType::F64, true),
    col("mu_quasistatic_stderr", ColType::F64, true),
    col("phi_quasistatic_stderr", ColType::F64, true),
];

fn field(c: &Col) -> Field {
    Field::new(c.name, c.ty.data_type(), c.nullable)
}

/// Arrow schema of the result rows as held in memory (results columns + `source_file`).
pub fn rows_schema() -> SchemaRef {
    let mut fields: Vec<Field> = result_columns().iter().map(field).collect();
    fields.push(Field::new(SOURCE_FILE, DataType::Utf8, false));
    Arc::new(Schema::new(fields))
}

/// Arrow schema of the atlas file (without key-value metadata).
pub fn atlas_schema() -> SchemaRef {
    let mut fields: Vec<Field> = rows_schema()
        .fields()
        .iter()
        .map(|f| (**f).clone())
        .collect();
    fields.extend(DERIVED_COLUMNS.iter().map(field));
    Arc::new(Schema::new(fields))
}
