//! The `elast` binary links libtorch (through elast-learn): embed its lib
//! folder as an rpath so that a plain `cargo run` finds it. elast-learn's
//! build script publishes the folder (`links = "elast_torch"`).

fn main() {
    if let Ok(lib) = std::env::var("DEP_ELAST_TORCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
