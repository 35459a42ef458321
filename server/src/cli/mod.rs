//! One module per subcommand, each a thin layer over library functions.

pub mod inspect;
