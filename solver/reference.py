"""Published reference values: the paper's Table 2 (El Baroudi & Razafimahery).

|omega| a1^2/nu of the lowest root per n, Table 1 parameters with a rigid vessel (FEM and exact
columns are identical as printed).  The printed values are mostly truncated, sometimes rounded,
to three decimals.  Entry both/n=3 (0.238) is a misprint: the exact model gives 0.2354 and no
sound speed or neighbouring root fits it.
"""

TABLE2: dict[str, dict[int, float]] = {
    "vacuum": {2: 1.557, 3: 4.367, 4: 8.275, 5: 13.188, 6: 19.015, 0: 21.24, 7: 25.668,
               1: 29.961, 8: 33.057, 9: 41.096, 10: 49.705},
    "outer": {2: 0.06, 3: 0.456, 4: 1.338, 0: 1.774, 5: 2.764, 1: 4.655, 6: 4.824, 7: 7.612,
              8: 11.206, 9: 15.661, 10: 20.999},
    "both": {2: 0.04, 3: 0.238, 4: 0.621, 5: 1.227, 0: 1.627, 6: 2.087, 7: 3.221, 1: 3.862,
             8: 4.639, 9: 6.342, 10: 8.322},
}

#: (case, n) -> why the printed value is not reproduced
TABLE2_MISPRINTS: dict[tuple[str, int], str] = {
    ("both", 3): "printed 0.238; the exact model gives 0.2354 (no sound speed or neighbouring "
                 "root fits): a misprint",
}

TABLE2_TOLERANCE = 1e-3
