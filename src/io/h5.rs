//! Small HDF5 helpers: attributes and datasets written without object timestamps, so the
//! same state always gives byte-identical files.

use crate::math::Vec3;
use hdf5::types::VarLenUnicode;
use hdf5::{Group, Location};

/// hdf5 result alias.
pub type H5Result<T> = hdf5::Result<T>;

/// Create a group without modification-time tracking.
pub fn group(parent: &Group, name: &str) -> H5Result<Group> {
    parent.create_group_builder().obj_track_times(false).create(name)
}

/// Scalar f64 attribute.
pub fn attr_f64(loc: &Location, name: &str, v: f64) -> H5Result<()> {
    loc.new_attr::<f64>().create(name)?.write_scalar(&v)
}

/// Scalar i32 attribute.
pub fn attr_i32(loc: &Location, name: &str, v: i32) -> H5Result<()> {
    loc.new_attr::<i32>().create(name)?.write_scalar(&v)
}

/// 1-D f64 array attribute.
pub fn attr_f64s(loc: &Location, name: &str, v: &[f64]) -> H5Result<()> {
    loc.new_attr::<f64>().shape(v.len()).create(name)?.write(v)
}

/// 1-D u32 array attribute.
pub fn attr_u32s(loc: &Location, name: &str, v: &[u32]) -> H5Result<()> {
    loc.new_attr::<u32>().shape(v.len()).create(name)?.write(v)
}

/// 1-D u64 array attribute.
pub fn attr_u64s(loc: &Location, name: &str, v: &[u64]) -> H5Result<()> {
    loc.new_attr::<u64>().shape(v.len()).create(name)?.write(v)
}

/// Variable-length UTF-8 string attribute.
pub fn attr_str(loc: &Location, name: &str, s: &str) -> H5Result<()> {
    let v: VarLenUnicode = s.parse().map_err(|e| hdf5::Error::from(format!("{e:?}")))?;
    loc.new_attr::<VarLenUnicode>().create(name)?.write_scalar(&v)
}

/// Read a string attribute.
pub fn read_attr_str(loc: &Location, name: &str) -> H5Result<String> {
    let v: VarLenUnicode = loc.attr(name)?.read_scalar()?;
    Ok(v.as_str().to_string())
}

/// Rows per piece when a dataset is converted or offset on the way to the file: the buffer
/// of one piece is all that exists beside the particle arrays.
const PIECE_ROWS: usize = 1 << 16;

/// 1-D f64 dataset, optionally stored as f32 (converted piece by piece).
pub fn dataset_f64(g: &Group, name: &str, v: &[f64], double: bool) -> H5Result<hdf5::Dataset> {
    if double {
        return g.new_dataset_builder().obj_track_times(false).with_data(v).create(name);
    }
    let ds = g.new_dataset_builder().obj_track_times(false).empty::<f32>().shape(v.len()).create(name)?;
    for (k, piece) in v.chunks(PIECE_ROWS).enumerate() {
        let f: Vec<f32> = piece.iter().map(|&x| x as f32).collect();
        let a = k * PIECE_ROWS;
        ds.write_slice(&f, a..a + piece.len())?;
    }
    Ok(ds)
}

/// (N, 3) dataset of vectors, optionally stored as f32 (`dataset_vec3_shifted` without shift).
pub fn dataset_vec3(g: &Group, name: &str, v: &[Vec3], double: bool) -> H5Result<hdf5::Dataset> {
    dataset_vec3_shifted(g, name, v, Vec3::zeros(), double)
}

/// (N, 3) dataset of the vectors `v` plus `shift`, optionally stored as f32. Unshifted double
/// precision is written straight from the vectors' memory; otherwise piece by piece
/// (`dataset_vec3_rows`), so that no shifted or converted copy of the whole field is made.
pub fn dataset_vec3_shifted(g: &Group, name: &str, v: &[Vec3], shift: Vec3, double: bool) -> H5Result<hdf5::Dataset> {
    if double && shift == Vec3::zeros() {
        let flat: &[f64] = bytemuck::cast_slice(v);
        let a = ndarray::ArrayView2::from_shape((v.len(), 3), flat).map_err(|e| hdf5::Error::from(e.to_string()))?;
        return g.new_dataset_builder().obj_track_times(false).with_data(a).create(name);
    }
    dataset_vec3_rows(g, name, v.len(), double, |i| v[i] + shift)
}

/// (n, 3) dataset whose row i is `row(i)`, computed and written piece by piece, optionally
/// stored as f32.
pub fn dataset_vec3_rows(
    g: &Group,
    name: &str,
    n: usize,
    double: bool,
    row: impl Fn(usize) -> Vec3,
) -> H5Result<hdf5::Dataset> {
    dataset_rows(g, name, n, double, |i| {
        let y = row(i);
        [y.x, y.y, y.z]
    })
}

/// (n, K) dataset of rows computed one by one, written in pieces (`dataset_vec3_rows` for
/// any row width: six for symmetric tensors).
pub fn dataset_rows<const K: usize>(
    g: &Group,
    name: &str,
    n: usize,
    double: bool,
    row: impl Fn(usize) -> [f64; K],
) -> H5Result<hdf5::Dataset> {
    let shape_err = |e: ndarray::ShapeError| hdf5::Error::from(e.to_string());
    let builder = g.new_dataset_builder().obj_track_times(false);
    let ds = if double { builder.empty::<f64>() } else { builder.empty::<f32>() }.shape((n, K)).create(name)?;
    for a in (0..n).step_by(PIECE_ROWS) {
        let b = (a + PIECE_ROWS).min(n);
        let sel = ndarray::s![a..b, ..];
        let values = (a..b).flat_map(&row);
        if double {
            let buf: Vec<f64> = values.collect();
            ds.write_slice(ndarray::ArrayView2::from_shape((b - a, K), &buf).map_err(shape_err)?, sel)?;
        } else {
            let buf: Vec<f32> = values.map(|x| x as f32).collect();
            ds.write_slice(ndarray::ArrayView2::from_shape((b - a, K), &buf).map_err(shape_err)?, sel)?;
        }
    }
    Ok(ds)
}

/// 1-D u64 dataset.
pub fn dataset_u64(g: &Group, name: &str, v: &[u64]) -> H5Result<hdf5::Dataset> {
    g.new_dataset_builder().obj_track_times(false).with_data(v).create(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fields longer than one piece come back whole: shifted vectors in f64 exactly as the
    /// sum, in f32 as its rounding; f64 values converted to f32 piece by piece.
    #[test]
    fn piecewise_datasets_equal_the_whole_field() {
        let n = 2 * PIECE_ROWS + 123;
        let v: Vec<Vec3> =
            (0..n).map(|i| Vec3::new(i as f64 * 0.37, -(i as f64).sqrt(), 1.0 / (1.0 + i as f64))).collect();
        let w: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
        let shift = Vec3::new(8192.0, 0.5, -3.25);
        let dir = tempfile::tempdir().unwrap();
        let f = hdf5::File::create(dir.path().join("t.hdf5")).unwrap();
        let g = f.create_group("g").unwrap();
        dataset_vec3_shifted(&g, "d", &v, shift, true).unwrap();
        dataset_vec3_shifted(&g, "s", &v, shift, false).unwrap();
        dataset_f64(&g, "w", &w, false).unwrap();
        let d: Vec<f64> = g.dataset("d").unwrap().read_raw().unwrap();
        let s: Vec<f32> = g.dataset("s").unwrap().read_raw().unwrap();
        let r: Vec<f32> = g.dataset("w").unwrap().read_raw().unwrap();
        assert_eq!(g.dataset("d").unwrap().shape(), vec![n, 3]);
        for (i, x) in v.iter().enumerate() {
            let y = x + shift;
            for k in 0..3 {
                assert_eq!(d[3 * i + k], y[k]);
                assert_eq!(s[3 * i + k], y[k] as f32);
            }
            assert_eq!(r[i], w[i] as f32);
        }
    }
}
