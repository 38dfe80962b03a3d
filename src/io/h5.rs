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

/// 1-D f64 dataset, optionally stored as f32.
pub fn dataset_f64(g: &Group, name: &str, v: &[f64], double: bool) -> H5Result<hdf5::Dataset> {
    if double {
        g.new_dataset_builder().obj_track_times(false).with_data(v).create(name)
    } else {
        let f: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        g.new_dataset_builder().obj_track_times(false).with_data(&f).create(name)
    }
}

/// (N, 3) dataset of vectors, optionally stored as f32. Double precision is written straight
/// from the vectors' memory (no copy).
pub fn dataset_vec3(g: &Group, name: &str, v: &[Vec3], double: bool) -> H5Result<hdf5::Dataset> {
    let flat: &[f64] = bytemuck::cast_slice(v);
    let shape = (v.len(), 3);
    if double {
        let a = ndarray::ArrayView2::from_shape(shape, flat).map_err(|e| hdf5::Error::from(e.to_string()))?;
        g.new_dataset_builder().obj_track_times(false).with_data(a).create(name)
    } else {
        let f: Vec<f32> = flat.iter().map(|&x| x as f32).collect();
        let a = ndarray::ArrayView2::from_shape(shape, &f).map_err(|e| hdf5::Error::from(e.to_string()))?;
        g.new_dataset_builder().obj_track_times(false).with_data(a).create(name)
    }
}

/// 1-D u64 dataset.
pub fn dataset_u64(g: &Group, name: &str, v: &[u64]) -> H5Result<hdf5::Dataset> {
    g.new_dataset_builder().obj_track_times(false).with_data(v).create(name)
}
