//! Test executables of this crate link libtorch through elast-learn: give them
//! the same rpath (a library's link args do not reach its dependents).

fn main() {
    if let Ok(lib) = std::env::var("DEP_ELAST_TORCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
