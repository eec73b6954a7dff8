//! Neighbourhood queries: k nearest neighbours, radius, mesh k-ring.
