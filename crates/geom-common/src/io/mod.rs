//! Mesh and point-cloud files: OBJ, PLY (ASCII and binary) and OFF.
