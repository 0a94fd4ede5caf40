//! Embeds libtorch's lib folder as an rpath in this crate's own test and bench
//! executables, and passes it on to dependents' build scripts.

fn main() {
    // torch-sys (links = "tch") exports the folder it linked against.
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
        println!("cargo:libtorch_lib={lib}");
    }
}
