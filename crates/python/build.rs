//! The extension links libtorch (through elast-learn): embed its lib folder
//! as an rpath so that `import elast` finds it without LD_LIBRARY_PATH
//! (elast-learn publishes the folder, `links = "elast_torch"`).

fn main() {
    if let Ok(lib) = std::env::var("DEP_ELAST_TORCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
