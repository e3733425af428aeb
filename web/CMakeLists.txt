# The hub's live web page (docs/web.md): `npm ci` into the build folder, then
# esbuild bundles web/src into ${CMAKE_BINARY_DIR}/web, which `mimu hub`
# serves by default. Its end-to-end test runs in Debian's headless Chromium.
find_program(MIMU_NPM npm)
find_program(MIMU_NODE node)
if(MIMU_NPM AND MIMU_NODE)
  set(_mimu_web_default ON)
else()
  set(_mimu_web_default OFF)
endif()
option(MIMU_WEB "Bundle the hub's web page (needs node and npm, and the npm registry once)"
       ${_mimu_web_default})
if(NOT MIMU_WEB)
  return()
endif()
if(NOT MIMU_NPM OR NOT MIMU_NODE)
  message(FATAL_ERROR "MIMU_WEB needs node and npm (scripts/install-deps.sh)")
endif()

set(_npm_dir ${CMAKE_BINARY_DIR}/web-npm)
set(_out ${CMAKE_BINARY_DIR}/web)
file(MAKE_DIRECTORY ${_npm_dir})  # npm ci runs in the folder it installs into
file(GLOB _web_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*)
add_custom_command(
  OUTPUT ${_npm_dir}/node_modules/.package-lock.json
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/package.json
          ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json ${_npm_dir}
  COMMAND ${MIMU_NPM} ci --no-audit --no-fund --loglevel=error
  WORKING_DIRECTORY ${_npm_dir}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
  COMMENT "npm ci (three, uplot, esbuild, playwright-core)"
  VERBATIM)
add_custom_command(
  OUTPUT ${_out}/index.html ${_out}/app.js ${_out}/app.css
  COMMAND ${CMAKE_COMMAND} -E env MIMU_NODE_MODULES=${_npm_dir}/node_modules
          ${MIMU_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/build.mjs ${_out}
  DEPENDS ${_npm_dir}/node_modules/.package-lock.json ${_web_src}
          ${CMAKE_CURRENT_SOURCE_DIR}/scripts/build.mjs
  COMMENT "Bundling the web page into ${_out}"
  VERBATIM)
add_custom_target(mimu_web ALL DEPENDS ${_out}/index.html)

find_program(MIMU_CHROMIUM chromium)
if(MIMU_BUILD_TESTS AND MIMU_CHROMIUM)
  add_test(NAME web_e2e
           COMMAND ${MIMU_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/test/e2e.mjs --mimu $<TARGET_FILE:mimu_cli>
                   --web-dir ${_out} --out ${CMAKE_BINARY_DIR}/web-test --chromium ${MIMU_CHROMIUM}
                   --node-modules ${_npm_dir}/node_modules)
  set_tests_properties(web_e2e PROPERTIES TIMEOUT 450 LABELS "web")
elseif(MIMU_BUILD_TESTS)
  message(STATUS "mimu: no chromium, the web page's end-to-end test is not registered")
endif()
