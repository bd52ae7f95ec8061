//! Arguments from Python, checked: arrays of any numeric dtype (or nested lists) converted
//! without numpy's silent wrap-around, shapes and lengths named in the error, durations.

use std::time::Duration;

use numpy::ndarray::{ArrayView1, ArrayView2, Dimension};
use numpy::{AllowTypeChange, PyArrayLike};
use pyo3::prelude::*;

use crate::group_error;

/// An array argument as `T`, cast by numpy from any numeric dtype or nested list, or a
/// `GroupError` naming it. For floats; integers go through [`whole`].
pub(crate) fn array<'py, T: numpy::Element, D: Dimension + 'py>(
    name: &str,
    a: &Bound<'py, PyAny>,
) -> PyResult<PyArrayLike<'py, T, D, AllowTypeChange>>
where
    for<'a> PyArrayLike<'py, T, D, AllowTypeChange>: FromPyObject<'a, 'py, Error = PyErr>,
{
    a.extract().map_err(|e: PyErr| not_an_array(a.py(), name, D::NDIM, &e))
}

/// Integer element types of the arguments, with the values they hold.
pub(crate) trait Whole: numpy::Element + Copy {
    const RANGE: &'static str;
    fn to_f64(self) -> f64;
}

macro_rules! whole {
    ($($t:ty: $range:literal),*) => {$(
        impl Whole for $t {
            const RANGE: &'static str = $range;
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
whole!(u8: "a whole number from 0 to 255", i32: "a whole number from -2^31 to 2^31 - 1",
       u64: "a whole number from 0 to 2^64 - 1");

/// An integer array argument, refused with a `GroupError` naming the entry unless every value
/// is exactly a `T`: numpy's own cast would wrap -1 to 2^64 - 1 and 256 to 0, and truncate
/// 1.9 to 1. It is cast twice: the `f64` copy shows those values, the `T` one keeps ids past
/// 2^53 exact.
pub(crate) fn whole<'py, T: Whole, D: Dimension + 'py>(
    name: &str,
    a: &Bound<'py, PyAny>,
) -> PyResult<PyArrayLike<'py, T, D, AllowTypeChange>>
where
    for<'a> PyArrayLike<'py, T, D, AllowTypeChange>: FromPyObject<'a, 'py, Error = PyErr>,
    for<'a> PyArrayLike<'py, f64, D, AllowTypeChange>: FromPyObject<'a, 'py, Error = PyErr>,
{
    let (cast, wide) = (array::<T, D>(name, a)?, array::<f64, D>(name, a)?);
    let (cast_view, wide_view) = (cast.as_array(), wide.as_array());
    let bad = cast_view.indexed_iter().zip(wide_view.iter()).find(|((_, v), w)| v.to_f64() != **w);
    if let Some(((at, _), w)) = bad {
        let at = format!("{at:?}");
        let at = at.trim_start_matches('(').trim_end_matches(')');
        return Err(group_error(a.py(), format!("{name}[{at}] = {w}: want {}", T::RANGE)));
    }
    drop(cast_view);
    Ok(cast)
}

fn not_an_array(py: Python<'_>, name: &str, ndim: Option<usize>, e: &PyErr) -> PyErr {
    let dims = ndim.map_or(String::new(), |n| format!(" {n}-dimensional"));
    group_error(py, format!("{name}: want a{dims} numeric array ({})", e.value(py)))
}

/// `a` if it has the shape `want`, else a `GroupError` naming the argument.
pub(crate) fn check_shape<'a, T>(
    py: Python<'_>,
    name: &str,
    a: ArrayView2<'a, T>,
    want: (usize, usize),
) -> PyResult<ArrayView2<'a, T>> {
    match a.dim() == want {
        true => Ok(a),
        false => Err(group_error(py, format!("{name} has shape {:?}, want {want:?}", a.dim()))),
    }
}

/// `a` if it has `want` entries, else a `GroupError` naming the argument.
pub(crate) fn check_len<'a, T>(
    py: Python<'_>,
    name: &str,
    a: ArrayView1<'a, T>,
    want: usize,
) -> PyResult<ArrayView1<'a, T>> {
    match a.len() == want {
        true => Ok(a),
        false => Err(group_error(py, format!("{name} has {} entries, want {want}", a.len()))),
    }
}

/// Seconds as a `Duration`, or a `BadRequestError` naming the argument.
pub(crate) fn seconds(py: Python<'_>, name: &str, s: f64, allow_zero: bool) -> PyResult<Duration> {
    match Duration::try_from_secs_f64(s) {
        Ok(d) if allow_zero || !d.is_zero() => Ok(d),
        _ => {
            let want = if allow_zero { "0 or a positive number" } else { "a positive number" };
            Err(crate::raise(py, "BadRequestError", format!("{name} = {s}: give {want} of seconds")))
        }
    }
}

/// A sample period in seconds as nanoseconds, or a `GroupError`: finite and positive.
pub(crate) fn period_ns(py: Python<'_>, name: &str, s: f64) -> PyResult<u64> {
    let ns = (s * 1e9).round();
    match ns >= 1.0 && ns < u64::MAX as f64 {
        true => Ok(ns as u64),
        false => Err(group_error(py, format!("{name} = {s}: give a positive number of seconds"))),
    }
}
