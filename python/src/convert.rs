//! numpy <-> nalgebra conversions. Outputs are built from owned `Vec`s (numpy takes the buffer,
//! no copy); small inputs (poses, K) are read element by element.

use nalgebra::{Matrix3, Point3};
use numpy::ndarray::{Array, Dimension, Ix2, IxDyn};
use numpy::{PyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use grasp_testbed::geometry::Pose;
use grasp_testbed::geometry::pose::{pose_from_rows, pose_to_rows};

/// A numpy array of `shape` over `data`, without copying it.
pub fn array<'py, T: numpy::Element, D: Dimension>(
    py: Python<'py>,
    shape: D,
    data: Vec<T>,
) -> PyResult<Bound<'py, PyArray<T, D>>> {
    let arr = Array::from_shape_vec(shape, data).map_err(|e| PyValueError::new_err(format!("array shape: {e}")))?;
    Ok(PyArray::from_owned_array(py, arr))
}

/// A 4×4 pose as a (4, 4) float64 array.
pub fn pose_to_py<'py>(py: Python<'py>, pose: &Pose) -> PyResult<Bound<'py, PyAny>> {
    let rows = pose_to_rows(pose);
    Ok(array(py, Ix2(4, 4), rows.iter().flatten().copied().collect())?.into_any())
}

/// A 3×3 matrix as a (3, 3) float64 array.
pub fn mat3_to_py<'py>(py: Python<'py>, m: &Matrix3<f64>) -> PyResult<Bound<'py, PyAny>> {
    let mut v = Vec::with_capacity(9);
    for r in 0..3 {
        for c in 0..3 {
            v.push(m[(r, c)]);
        }
    }
    Ok(array(py, Ix2(3, 3), v)?.into_any())
}

/// Reads any array-like of float64-convertible numbers with the given shape (`None` = any size).
pub fn floats(obj: &Bound<'_, PyAny>, what: &str, shape: &[Option<usize>]) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| PyTypeError::new_err(format!("{what}: expected an array of numbers ({e})")))?;
    let arr: PyReadonlyArrayDyn<f64> =
        arr.extract().map_err(|e: PyErr| PyTypeError::new_err(format!("{what}: {e}")))?;
    let dims = arr.shape().to_vec();
    let ok = dims.len() == shape.len() && dims.iter().zip(shape).all(|(d, s)| s.is_none_or(|s| s == *d));
    if !ok {
        let want: Vec<String> = shape.iter().map(|s| s.map_or("N".to_string(), |n| n.to_string())).collect();
        return Err(PyValueError::new_err(format!("{what}: expected shape ({}), got {dims:?}", want.join(", "))));
    }
    let data = match arr.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => arr.as_array().iter().copied().collect(),
    };
    Ok((data, dims))
}

/// A (4, 4) array-like as a pose (rotation re-orthonormalised by nalgebra).
pub fn pose_from_py(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Pose> {
    let (v, _) = floats(obj, what, &[Some(4), Some(4)])?;
    let mut rows = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            rows[r][c] = v[r * 4 + c];
        }
    }
    if !v.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!("{what}: the pose has non-finite entries")));
    }
    Ok(pose_from_rows(&rows))
}

/// A (3, 3) array-like as a matrix.
pub fn mat3_from_py(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Matrix3<f64>> {
    let (v, _) = floats(obj, what, &[Some(3), Some(3)])?;
    Ok(Matrix3::from_row_slice(&v))
}

/// An (N, 3) array-like as points.
pub fn points_from_py(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Point3<f64>>> {
    let (v, _) = floats(obj, what, &[None, Some(3)])?;
    Ok(v.chunks_exact(3).map(|p| Point3::new(p[0], p[1], p[2])).collect())
}

/// Points as an (N, 3) float64 array.
pub fn points_to_py<'py>(py: Python<'py>, points: &[Point3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let v: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    Ok(array(py, Ix2(points.len(), 3), v)?.into_any())
}

/// Poses as an (N, 4, 4) float64 array.
pub fn poses_to_py<'py>(py: Python<'py>, poses: &[Pose]) -> PyResult<Bound<'py, PyAny>> {
    let v: Vec<f64> = poses.iter().flat_map(|p| pose_to_rows(p).into_iter().flatten()).collect();
    Ok(array(py, IxDyn(&[poses.len(), 4, 4]), v)?.into_any())
}

/// (N, 4, 4) array-like (or a list of 4×4) as poses.
pub fn poses_from_py(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Pose>> {
    let (v, _) = floats(obj, what, &[None, Some(4), Some(4)])?;
    Ok(v.chunks_exact(16)
        .map(|m| {
            let mut rows = [[0.0; 4]; 4];
            for r in 0..4 {
                rows[r].copy_from_slice(&m[r * 4..r * 4 + 4]);
            }
            pose_from_rows(&rows)
        })
        .collect())
}

/// `json.loads(text)`.
pub fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A Python value (dict, list, str, int, float, bool, None; numpy scalars and arrays via
/// `tolist()`) as JSON, exactly: floats are taken as f64 values, never re-parsed from text
/// (serde_json's default text parser is not correctly rounded, so `json.dumps` -> serde_json
/// could move a float by one ulp).
pub fn py_to_json(obj: &Bound<'_, PyAny>) -> PyResult<serde_json::Value> {
    use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
    use serde_json::Value;
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::from(i));
        }
        return Ok(Value::from(obj.extract::<u64>()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        let f: f64 = obj.extract()?;
        return Ok(serde_json::Number::from_f64(f).map(Value::Number).unwrap_or(Value::Null));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = serde_json::Map::new();
        for (k, v) in d.iter() {
            m.insert(k.extract::<String>()?, py_to_json(&v)?);
        }
        return Ok(Value::Object(m));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        return Ok(Value::Array(obj.try_iter()?.map(|x| py_to_json(&x?)).collect::<PyResult<_>>()?));
    }
    if obj.hasattr("tolist")? {
        return py_to_json(&obj.call_method0("tolist")?);
    }
    Err(PyTypeError::new_err(format!("{} is not JSON data", obj.get_type().name()?)))
}
