# The floor row: returns the identity transform.
{}
