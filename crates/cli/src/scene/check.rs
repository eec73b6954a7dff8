//! Range checks that name the offending key.

use anyhow::{Result, bail};

/// `value` must be finite and > 0.
pub fn positive(key: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        bail!("key `{key}` = {value}: must be a finite number > 0");
    }
    Ok(())
}

/// `value` must lie in `[lo, hi)`.
pub fn in_half_open(key: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if !(value >= lo && value < hi) {
        bail!("key `{key}` = {value}: must satisfy {lo} <= {key} < {hi}");
    }
    Ok(())
}

/// `value` must lie in `(lo, hi]`.
pub fn in_open_closed(key: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if !(value > lo && value <= hi) {
        bail!("key `{key}` = {value}: must satisfy {lo} < {key} <= {hi}");
    }
    Ok(())
}

/// `value` must be at least `min`.
pub fn at_least(key: &str, value: usize, min: usize) -> Result<()> {
    if value < min {
        bail!("key `{key}` = {value}: must be at least {min}");
    }
    Ok(())
}

/// `lo < hi`, both finite and positive.
pub fn ordered_positive(lo_key: &str, lo: f64, hi_key: &str, hi: f64) -> Result<()> {
    positive(lo_key, lo)?;
    positive(hi_key, hi)?;
    if lo >= hi {
        bail!("key `{lo_key}` = {lo} must be smaller than `{hi_key}` = {hi}");
    }
    Ok(())
}

/// Whether `name` can serve as a single folder name.
pub fn is_file_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\', '\0'])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_key_and_the_rule() {
        let e = positive("material.thickness", -1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("material.thickness") && e.contains("> 0"), "{e}");
        assert!(positive("x", f64::NAN).is_err());
        assert!(positive("x", f64::INFINITY).is_err());
        assert!(in_half_open("material.poisson", 0.5, 0.0, 0.5).is_err());
        assert!(in_half_open("material.poisson", 0.0, 0.0, 0.5).is_ok());
        assert!(in_open_closed("t", 0.0, 0.0, 1.0).is_err());
        assert!(in_open_closed("t", 1.0, 0.0, 1.0).is_ok());
        assert!(at_least("k", 2, 3).is_err());
        assert!(ordered_positive("a", 2.0, "b", 1.0).is_err());
        assert!(!is_file_name("a/b") && !is_file_name("..") && is_file_name("disk_to_sphere"));
    }
}
