// A shared object without the mimu_plugin_entry symbol.
extern "C" __attribute__((visibility("default"))) int some_other_library_function(void) {
  return 42;
}
