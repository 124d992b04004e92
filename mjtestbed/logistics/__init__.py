"""logistics subpackage."""
