//! Newton minimisation with a backtracking line search.
