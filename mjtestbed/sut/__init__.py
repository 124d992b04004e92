"""sut subpackage."""
