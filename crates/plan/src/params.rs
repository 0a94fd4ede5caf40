//! Parameters declared with their ranges (in the manner of OMPL's parameter
//! declarations): a configuration lists every checked parameter once, as a
//! row of name, value, range and the error that reports a value outside the
//! range, and validation walks the table in order.

/// The values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Range {
    /// An integer `>= 1`.
    AtLeastOne,
    /// A probability in `[0, 1]`.
    Probability,
    /// A finite number `>= 0`.
    NonNegative,
    /// A finite number `> 0`.
    Positive,
    /// Any number but NaN.
    NotNan,
}

impl Range {
    /// Whether `v` lies in the range (NaN lies in none).
    pub(crate) fn contains(self, v: f64) -> bool {
        match self {
            Range::AtLeastOne => v >= 1.0,
            Range::Probability => (0.0..=1.0).contains(&v),
            Range::NonNegative => v.is_finite() && v >= 0.0,
            Range::Positive => v.is_finite() && v > 0.0,
            Range::NotNan => !v.is_nan(),
        }
    }
}

/// One row of a parameter table. Counts and `f32` values convert to `f64`
/// exactly (counts up to 2^53), so the error gets back the value as given.
pub(crate) struct Param<E> {
    pub name: &'static str,
    /// `None`: the parameter is not set, which every range allows.
    pub value: Option<f64>,
    pub range: Range,
    /// The error for a value outside the range, from the name and value.
    pub error: fn(&'static str, f64) -> E,
}

impl<E> Param<E> {
    pub(crate) fn new(
        name: &'static str,
        value: impl Into<Option<f64>>,
        range: Range,
        error: fn(&'static str, f64) -> E,
    ) -> Self {
        Param {
            name,
            value: value.into(),
            range,
            error,
        }
    }

    /// The row's error if its value is set and outside its range.
    pub(crate) fn check(&self) -> Result<(), E> {
        match self.value {
            Some(v) if !self.range.contains(v) => Err((self.error)(self.name, v)),
            _ => Ok(()),
        }
    }
}

/// Checks the rows in order; the first violation is the error.
pub(crate) fn check_all<E>(rows: &[Param<E>]) -> Result<(), E> {
    rows.iter().try_for_each(Param::check)
}

/// A count as a table value.
pub(crate) fn count(n: usize) -> f64 {
    n as f64
}

/// An optional `f32` as a table value.
pub(crate) fn opt(v: Option<f32>) -> Option<f64> {
    v.map(f64::from)
}
