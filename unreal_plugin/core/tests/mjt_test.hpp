// A minimal test harness: MJT_TEST(name) registers a case; MJT_CHECK* record failures and keep
// going. main() runs every case (or those named on the command line) and prints
// "N passed, N failed" so that CI's log readers see the count.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace mjt_test {

struct Case {
    const char* name;
    std::function<void()> fn;
};

inline std::vector<Case>& registry() {
    static std::vector<Case> cases;
    return cases;
}

inline int& failures_in_case() {
    static int n = 0;
    return n;
}

struct Registrar {
    Registrar(const char* name, std::function<void()> fn) { registry().push_back({name, std::move(fn)}); }
};

inline void report(const char* file, int line, const std::string& what) {
    ++failures_in_case();
    std::printf("    %s:%d: %s\n", file, line, what.c_str());
}

inline int run_all(int argc, char** argv) {
    int passed = 0;
    int failed = 0;
    for (const Case& c : registry()) {
        if (argc > 1) {
            bool wanted = false;
            for (int i = 1; i < argc; ++i) wanted = wanted || std::strcmp(argv[i], c.name) == 0;
            if (!wanted) continue;
        }
        failures_in_case() = 0;
        c.fn();
        if (failures_in_case() == 0) {
            ++passed;
            std::printf("[ PASS ] %s\n", c.name);
        } else {
            ++failed;
            std::printf("[ FAIL ] %s\n", c.name);
        }
    }
    std::printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 && passed > 0 ? 0 : 1;
}

}  // namespace mjt_test

#define MJT_CONCAT_INNER(a, b) a##b
#define MJT_CONCAT(a, b) MJT_CONCAT_INNER(a, b)
#define MJT_TEST(name)                                                                   \
    static void MJT_CONCAT(mjt_test_fn_, name)();                                        \
    static const mjt_test::Registrar MJT_CONCAT(mjt_test_reg_, name)(#name,              \
                                                                     &MJT_CONCAT(mjt_test_fn_, name)); \
    static void MJT_CONCAT(mjt_test_fn_, name)()

#define MJT_CHECK(cond)                                                               \
    do {                                                                              \
        if (!(cond)) mjt_test::report(__FILE__, __LINE__, std::string("CHECK ") + #cond); \
    } while (0)

#define MJT_CHECK_NEAR(a, b, tol)                                                             \
    do {                                                                                      \
        const double mjt_a_ = (a);                                                            \
        const double mjt_b_ = (b);                                                            \
        if (!(std::fabs(mjt_a_ - mjt_b_) <= (tol)))                                           \
            mjt_test::report(__FILE__, __LINE__,                                              \
                             std::string("NEAR ") + #a + " = " + std::to_string(mjt_a_) + " vs " + \
                                 #b + " = " + std::to_string(mjt_b_) + " (tol " #tol ")");    \
    } while (0)

#define MJT_CHECK_EQ(a, b)                                                                 \
    do {                                                                                   \
        if (!((a) == (b))) mjt_test::report(__FILE__, __LINE__, std::string("EQ ") + #a + " == " + #b); \
    } while (0)

#define MJT_TEST_MAIN() \
    int main(int argc, char** argv) { return mjt_test::run_all(argc, argv); }
