// Migrations and templates are embedded at compile time; a change to either must rebuild.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
    println!("cargo:rerun-if-changed=web/templates");
}
