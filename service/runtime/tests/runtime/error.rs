//! Errors name their file or value.

use margbus_runtime::error::*;

#[test]
fn each_error_names_its_file_or_value() {
    let e = Error::file(
        "/x/cal.toml",
        Action::Read,
        std::io::Error::from(std::io::ErrorKind::NotFound),
    );
    assert!(
        e.to_string().starts_with("cannot read /x/cal.toml: "),
        "{e}"
    );
    assert!(std::error::Error::source(&e).is_some());
    let e = Error::value("--export", "marg@0", "the rate must be in (0, 10000] Hz");
    assert_eq!(
        String::from(e),
        "--export marg@0: the rate must be in (0, 10000] Hz"
    );
}
