//! The `fourbar` command-line tool.

fn main() {
    println!("fourbar");
}
