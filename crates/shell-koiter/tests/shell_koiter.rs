//! Integration tests of `shell-koiter`.

mod shell_koiter_tests;
