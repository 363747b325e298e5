"""Native (C) builds of the fullcar FMUs: FMI 2.0 and 3.0 from one framework and model code."""
