//! The robot model file with the identified stiffness: the input model's text with each
//! `[[joint]]`'s `stiffness_nm_per_rad` replaced, its comments and layout kept, and checked by
//! loading it back.

use deflection::{ModelError, RobotModel};

/// Why the model file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// The input model's text is not TOML as expected.
    #[error("{source_name}: {message}")]
    Input {
        /// The input model.
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// The written model does not load back with the new stiffness.
    #[error("the model written does not load back: {0}")]
    Check(#[from] ModelError),
    /// The stiffness read back differs from what was written.
    #[error("joint {joint}: wrote {written} N·m/rad, read back {read}")]
    Mismatch {
        /// 1-based joint.
        joint: usize,
        /// Written.
        written: f64,
        /// Read back.
        read: f64,
    },
}

/// Six significant digits as a TOML float (e.g. `5.50833e6`).
fn toml_float(v: f64) -> Result<toml_edit::Value, String> {
    format!("{v:.5e}")
        .parse::<toml_edit::Value>()
        .map_err(|e| e.to_string())
}

/// The model text `text` (from `source_name`) with joint stiffness `stiffness` (N·m/rad, joints
/// 1 to 6, written to six significant digits) and `comment` (lines prefixed with `# `) at the
/// top. The result is checked by loading it: it is a valid model whose stiffness is the one
/// written.
pub fn with_stiffness(
    text: &str,
    source_name: &str,
    stiffness: &[f64; 6],
    comment: &str,
) -> Result<String, ModelFileError> {
    let input = |message: String| ModelFileError::Input {
        source_name: source_name.to_string(),
        message,
    };
    // The input must be a valid model to begin with.
    RobotModel::from_toml_str(text, source_name)?;
    let mut doc = text
        .parse::<toml_edit::DocumentMut>()
        .map_err(|e| input(e.to_string()))?;
    let joints = doc
        .get_mut("joint")
        .and_then(|j| j.as_array_of_tables_mut())
        .ok_or_else(|| input("no [[joint]] array of tables".into()))?;
    if joints.len() != 6 {
        return Err(input(format!(
            "expected 6 [[joint]] tables, found {}",
            joints.len()
        )));
    }
    for (i, table) in joints.iter_mut().enumerate() {
        let mut value = toml_float(stiffness[i]).map_err(input)?;
        if let Some(old) = table.get("stiffness_nm_per_rad").and_then(|v| v.as_value()) {
            let decor = old.decor().clone();
            *value.decor_mut() = decor;
        }
        table.insert("stiffness_nm_per_rad", toml_edit::Item::Value(value));
    }
    let mut out = String::new();
    for line in comment.lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    out.push_str(&doc.to_string());
    let back = RobotModel::from_toml_str(&out, "<identified model>")?;
    for (i, k) in stiffness.iter().enumerate() {
        let written = toml_float(*k)
            .ok()
            .and_then(|v| v.as_float())
            .unwrap_or(f64::NAN);
        let read = back.joints[i].stiffness;
        if read != written {
            return Err(ModelFileError::Mismatch {
                joint: i + 1,
                written,
                read,
            });
        }
    }
    Ok(out)
}
