//! Wavefront OBJ meshes (with MTL materials) for the native format.
