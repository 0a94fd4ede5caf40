//! One file per subcommand: its flags (`Args`) and `run`.

pub mod collect;
pub mod demo;
pub mod eval;
pub mod inspect;
pub mod oracle;
pub mod plan;
pub mod report;
pub mod reproduce;
pub mod testcases;
pub mod train;
