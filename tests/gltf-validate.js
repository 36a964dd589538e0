// tests/gltf-validate.js - runs the Khronos glTF validator (the npm package
// gltf-validator; `make validator` installs it into build/node_modules) on
// one .gltf or .glb file: prints its counts of errors, warnings and infos
// and exits 0 only when there are no errors and no warnings.
const validator = require('gltf-validator');
const fs = require('fs');
const file = process.argv[2];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {uri: file}).then(
    (report) => {
        const i = report.issues;
        console.log(`${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ` +
                    `${i.numInfos} infos (gltf-validator ${report.validatorVersion})`);
        for (const m of i.messages.slice(0, 10)) console.log(`  ${m.code}: ${m.message} ${m.pointer || ''}`);
        process.exit(i.numErrors || i.numWarnings ? 1 : 0);
    },
    (e) => { console.error(`${file}: ${e}`); process.exit(2); });
