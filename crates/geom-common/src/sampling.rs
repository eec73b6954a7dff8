//! Seeded sampling of mesh surfaces and volumes into point clouds.
