//! The text of an error with its causes, for the fields of the outputs that hold one.

/// The message of `e` followed by each of its causes: `outer: inner: …`.
pub fn with_causes(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
